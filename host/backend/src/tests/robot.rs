//! The driver-backed robot over the simulated Cobot Magic and its world.

use momastage_robot as drv;
use momastage_runtime::caps::{CapabilityError, Robot as _};
use momastage_runtime::caps::{Image, ImageEncoding, Observation};
use momastage_scene::Scene;

use crate::robot::*;
use crate::setup::{SimSetup, simulated};

fn scene() -> Scene {
    Scene::load("set-table-per-object").expect("built-in scene")
}

fn decode(image: &Image) -> (u32, u32, Vec<u8>) {
    assert_eq!(image.encoding, ImageEncoding::Png);
    let decoder = png::Decoder::new(std::io::Cursor::new(&image.data[..]));
    let mut reader = decoder.read_info().expect("png header");
    let mut buf = vec![0; reader.output_buffer_size().expect("size")];
    let info = reader.next_frame(&mut buf).expect("png frame");
    buf.truncate(info.buffer_size());
    (info.width, info.height, buf)
}

#[test]
fn the_simulated_robot_has_rendered_cameras() {
    let scene = scene();
    let sim = simulated(&scene, &SimSetup::default()).expect("simulated robot");
    let robot = &sim.robot;
    assert_eq!(robot.cameras(), ["head", "right-wrist"]);
    let head = robot.capture("head").expect("head frame");
    assert_eq!(head.camera, "head");
    assert_eq!((head.width, head.height), crate::render::HEAD_SIZE);
    let (w, h, pixels) = decode(&head);
    assert_eq!((w, h), crate::render::HEAD_SIZE);
    // The robot marker is where the simulator says the base is.
    let layout = crate::render::Layout::new(&scene, w, h).expect("layout");
    let pose = sim.world.true_pose();
    let (x, y) = layout.to_pixel(pose.x, pose.y);
    let i = (y as usize * w as usize + x as usize) * 3;
    let centre = [pixels[i], pixels[i + 1], pixels[i + 2]];
    assert!(
        centre == crate::render::ROBOT || centre == crate::render::NOSE,
        "{centre:?} at the robot's pose"
    );
    // The same state gives the same frame; the wrist sees open jaws.
    assert_eq!(robot.capture("head").expect("again").data, head.data);
    let wrist = robot.capture("right-wrist").expect("wrist frame");
    assert_eq!(
        (wrist.width, wrist.height),
        crate::render::WRIST_SIZE,
        "{}",
        wrist.camera
    );
    match robot.capture("left-wrist") {
        Err(CapabilityError::InvalidArgument(m)) => {
            assert!(
                m.contains("\"left-wrist\"") && m.contains("head, right-wrist"),
                "{m}"
            );
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn without_a_simulated_world_there_are_no_cameras() {
    let scene = scene();
    let (drivers, _sim) = drv::Robot::simulated(drv::SimOptions::default()).expect("drivers");
    let robot = DriverRobot::new(drivers, &scene, None);
    assert!(robot.cameras().is_empty());
    match robot.capture("head") {
        Err(CapabilityError::InvalidArgument(m)) => {
            assert!(m.contains("\"head\"") && m.contains("no cameras"), "{m}");
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn skills_reach_the_configured_policies() {
    let scene = scene();
    let sim = simulated(&scene, &SimSetup::default()).expect("simulated robot");
    let robot = &sim.robot;
    let obs = || Observation {
        instruction: "reach".to_owned(),
        images: Vec::new(),
        proprio: robot.arm_state("right").expect("arm").positions,
    };
    match robot.run_policy("reach", obs()) {
        Err(CapabilityError::InvalidArgument(m)) => assert!(m.contains("\"reach\""), "{m}"),
        other => panic!("{other:?}"),
    }
    let config: crate::policies::PoliciesConfig = toml::from_str(
        "[reach]\nkind = \"scripted\"\ntarget = [0.0, 0.9, -0.9, 0.0, 0.7, 0.0]\nsteps = 5\n",
    )
    .expect("config");
    robot.set_policies(crate::policies::Policies::from_config(&config).expect("valid"));
    let chunk = robot.run_policy("reach", obs()).expect("chunk");
    assert_eq!(chunk.actions.len(), 5);
    assert_eq!(
        chunk.actions.last().map(Vec::as_slice),
        Some(&[0.0, 0.9, -0.9, 0.0, 0.7, 0.0][..])
    );
    match robot.run_policy("grasp", obs()) {
        Err(CapabilityError::InvalidArgument(m)) => {
            assert!(m.contains("\"grasp\"") && m.contains("reach"), "{m}");
        }
        other => panic!("{other:?}"),
    }
}
