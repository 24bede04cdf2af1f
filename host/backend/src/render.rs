//! Simulated camera frames: a top-down view of the scene for the `head`
//! camera and a view between the jaws for each wrist camera.
//!
//! The head frame draws, over a grey floor, every region of the scene as a
//! pale rectangle (its floor geometry, north up), each receptacle's reach
//! region with a dark brown rim while the receptacle is closed, every
//! object resting in a region as a saturated square inside that region,
//! and the robot at its true pose as a black disc with a white nose toward
//! its heading. An object a gripper holds is drawn on the robot's rim on
//! that gripper's side (left gripper to the left of the heading, right to
//! the right, a single gripper in front). Lost objects are not drawn.
//!
//! A wrist frame shows the two jaws, apart in proportion to the jaw
//! opening, and the held object's colour between them.
//!
//! Colours come from the scene alone ([`object_colour`],
//! [`region_colour`]: each object's and region's place in the scene's
//! lists), so the same world state always gives the same bytes. Frames are encoded as PNG ([`encode_png`]).

use momastage_runtime::caps;
use std::collections::BTreeMap;

use crate::error::{Error, Result};
use serde::Serialize;

use momastage_scene::{Pose2d, Scene};

/// Size of the head camera frame, pixels.
pub const HEAD_SIZE: (u32, u32) = (320, 240);
/// Size of a wrist camera frame, pixels.
pub const WRIST_SIZE: (u32, u32) = (160, 120);
/// The floor outside every region.
pub const FLOOR: [u8; 3] = [96, 96, 96];
/// Region outlines.
pub const OUTLINE: [u8; 3] = [48, 48, 48];
/// The rim of a closed receptacle's reach region.
pub const CLOSED_RIM: [u8; 3] = [110, 62, 20];
/// The robot's body.
pub const ROBOT: [u8; 3] = [16, 16, 16];
/// The robot's nose, toward its heading.
pub const NOSE: [u8; 3] = [250, 250, 250];
/// The jaws in a wrist frame.
pub const JAW: [u8; 3] = [40, 40, 48];
/// Side of an object's square in the head frame, pixels.
pub const OBJECT_PX: i32 = 8;
/// Robot body radius, metres (the Cobot Magic's footprint, roughly).
pub const ROBOT_RADIUS: f64 = 0.3;
/// Margin around the regions in the head frame, pixels.
const MARGIN: f64 = 6.0;

/// Where an object physically is.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ObjectLocation {
    /// Resting in a region.
    Resting(String),
    /// Between the fingers of a gripper.
    Held(String),
    /// Fell out of the workspace: nothing can reach it.
    Lost,
}

/// An RGB8 frame, row-major.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Canvas {
    pub width: u32,
    pub height: u32,
    /// `width * height * 3` bytes.
    pub pixels: Vec<u8>,
}

impl Canvas {
    fn new(width: u32, height: u32, fill: [u8; 3]) -> Canvas {
        let n = width as usize * height as usize;
        Canvas {
            width,
            height,
            pixels: fill.iter().copied().cycle().take(n * 3).collect(),
        }
    }

    /// The colour at `(x, y)`, `None` outside the frame.
    #[must_use]
    pub fn pixel(&self, x: i32, y: i32) -> Option<[u8; 3]> {
        let i = self.index(x, y)?;
        Some([self.pixels[i], self.pixels[i + 1], self.pixels[i + 2]])
    }

    fn index(&self, x: i32, y: i32) -> Option<usize> {
        let (x, y) = (usize::try_from(x).ok()?, usize::try_from(y).ok()?);
        (x < self.width as usize && y < self.height as usize)
            .then(|| (y * self.width as usize + x) * 3)
    }

    fn put(&mut self, x: i32, y: i32, c: [u8; 3]) {
        if let Some(i) = self.index(x, y) {
            self.pixels[i..i + 3].copy_from_slice(&c);
        }
    }

    /// Fill the pixels `x0..x1` × `y0..y1` (clipped).
    fn rect(&mut self, x0: i32, y0: i32, x1: i32, y1: i32, c: [u8; 3]) {
        for y in y0.max(0)..y1.min(self.height as i32) {
            for x in x0.max(0)..x1.min(self.width as i32) {
                self.put(x, y, c);
            }
        }
    }

    /// A `t`-pixel frame just inside `x0..x1` × `y0..y1`.
    fn border(&mut self, x0: i32, y0: i32, x1: i32, y1: i32, t: i32, c: [u8; 3]) {
        self.rect(x0, y0, x1, y0 + t, c);
        self.rect(x0, y1 - t, x1, y1, c);
        self.rect(x0, y0, x0 + t, y1, c);
        self.rect(x1 - t, y0, x1, y1, c);
    }

    fn disc(&mut self, cx: f64, cy: f64, r: f64, c: [u8; 3]) {
        let (x0, x1) = ((cx - r).floor() as i32, (cx + r).ceil() as i32);
        let (y0, y1) = ((cy - r).floor() as i32, (cy + r).ceil() as i32);
        for y in y0..=y1 {
            for x in x0..=x1 {
                let (dx, dy) = (f64::from(x) + 0.5 - cx, f64::from(y) + 0.5 - cy);
                if dx * dx + dy * dy <= r * r {
                    self.put(x, y, c);
                }
            }
        }
    }

    /// A filled triangle (pixel centres inside the three edges).
    fn triangle(&mut self, p: [(f64, f64); 3], c: [u8; 3]) {
        let xs = p.map(|q| q.0);
        let ys = p.map(|q| q.1);
        let min = |v: [f64; 3]| v.iter().copied().fold(f64::INFINITY, f64::min);
        let max = |v: [f64; 3]| v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let edge = |a: (f64, f64), b: (f64, f64), x: f64, y: f64| {
            (b.0 - a.0) * (y - a.1) - (b.1 - a.1) * (x - a.0)
        };
        for y in min(ys).floor() as i32..=max(ys).ceil() as i32 {
            for x in min(xs).floor() as i32..=max(xs).ceil() as i32 {
                let (px, py) = (f64::from(x) + 0.5, f64::from(y) + 0.5);
                let e = [
                    edge(p[0], p[1], px, py),
                    edge(p[1], p[2], px, py),
                    edge(p[2], p[0], px, py),
                ];
                if e.iter().all(|v| *v >= 0.0) || e.iter().all(|v| *v <= 0.0) {
                    self.put(x, y, c);
                }
            }
        }
    }
}

/// FNV-1a over the name: a stable hash (no per-process seed).
fn stable_hash(name: &str) -> u64 {
    name.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

fn hsv(h: f64, s: f64, v: f64) -> [u8; 3] {
    let c = v * s;
    let hp = h.rem_euclid(360.0) / 60.0;
    let x = c * (1.0 - (hp % 2.0 - 1.0).abs());
    let (r, g, b) = match hp as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    [r, g, b].map(|u| ((u + m) * 255.0).round().clamp(0.0, 255.0) as u8)
}

/// A hue for the `index`-th of a list: successive indices are a golden
/// angle apart, so any number of them stay well spread. A name the list
/// does not have gets a hue from its hash.
fn hue(index: Option<usize>, name: &str) -> f64 {
    match index {
        Some(i) => 15.0 + i as f64 * 137.507_764,
        None => (stable_hash(name) % 360) as f64,
    }
}

/// The colour object `name` is drawn in: saturated, from its place in the
/// scene's object list.
#[must_use]
pub fn object_colour(scene: &Scene, name: &str) -> [u8; 3] {
    let i = scene.objects.iter().position(|o| o.name == name);
    hsv(hue(i, name), 0.9, 0.85)
}

/// The colour region `name` is filled with: pale, from its place in the
/// scene's region list.
#[must_use]
pub fn region_colour(scene: &Scene, name: &str) -> [u8; 3] {
    let i = scene.regions.iter().position(|r| r.name == name);
    hsv(hue(i, name) + 60.0, 0.25, 0.88)
}

/// Maps the map frame (metres, x east, y north) onto head-frame pixels
/// (x right, y down), fitting every region with a margin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Layout {
    min: (f64, f64),
    max: (f64, f64),
    scale: f64,
    offset: (f64, f64),
    height: u32,
}

impl Layout {
    /// The layout of `scene` in a `width`×`height` frame.
    ///
    /// # Errors
    /// A scene without regions, or with an empty or non-finite extent.
    pub fn new(scene: &Scene, width: u32, height: u32) -> Result<Layout> {
        if scene.regions.is_empty() {
            return Err(Error::Render(format!(
                "scene {} has no regions to draw",
                scene.name
            )));
        }
        let mut min = (f64::INFINITY, f64::INFINITY);
        let mut max = (f64::NEG_INFINITY, f64::NEG_INFINITY);
        for r in &scene.regions {
            min = (min.0.min(r.area.min[0]), min.1.min(r.area.min[1]));
            max = (max.0.max(r.area.max[0]), max.1.max(r.area.max[1]));
        }
        let (w, h) = (max.0 - min.0, max.1 - min.1);
        if !(w.is_finite() && h.is_finite() && w > 0.0 && h > 0.0) {
            return Err(Error::Render(format!(
                "scene {}: the regions span {w} m × {h} m, nothing to draw",
                scene.name
            )));
        }
        let avail = (
            f64::from(width) - 2.0 * MARGIN,
            f64::from(height) - 2.0 * MARGIN,
        );
        let scale = (avail.0 / w).min(avail.1 / h);
        let offset = (
            (f64::from(width) - w * scale) / 2.0,
            (f64::from(height) - h * scale) / 2.0,
        );
        Ok(Layout {
            min,
            max,
            scale,
            offset,
            height,
        })
    }

    /// Pixels per metre.
    #[must_use]
    pub fn scale(&self) -> f64 {
        self.scale
    }

    /// The point `(x, y)` of the map in pixel coordinates (fractional).
    #[must_use]
    pub fn to_pixel(&self, x: f64, y: f64) -> (f64, f64) {
        (
            self.offset.0 + (x - self.min.0) * self.scale,
            f64::from(self.height) - self.offset.1 - (y - self.min.1) * self.scale,
        )
    }

    /// The pixel rectangle `(x0, y0, x1, y1)` of a map rectangle.
    fn rect(&self, min: [f64; 2], max: [f64; 2]) -> (i32, i32, i32, i32) {
        let (x0, y1) = self.to_pixel(min[0], min[1]);
        let (x1, y0) = self.to_pixel(max[0], max[1]);
        (
            x0.round() as i32,
            y0.round() as i32,
            x1.round() as i32,
            y1.round() as i32,
        )
    }
}

/// What the head camera sees: the scene's geometry and the world's state.
#[derive(Debug, Clone, Copy)]
pub struct WorldView<'a> {
    pub scene: &'a Scene,
    pub objects: &'a BTreeMap<String, ObjectLocation>,
    pub flags: &'a BTreeMap<String, bool>,
    /// The robot's true pose in the map frame.
    pub robot: Pose2d,
}

/// The top-left pixel of each resting object's square, by object: objects
/// of one region in name order, left to right and top to bottom from the
/// region's top-left corner.
fn resting_squares(view: &WorldView<'_>, layout: &Layout) -> BTreeMap<String, (i32, i32)> {
    let mut out = BTreeMap::new();
    let step = OBJECT_PX + 3;
    for r in &view.scene.regions {
        let (x0, y0, x1, _) = layout.rect(r.area.min, r.area.max);
        let per_row = ((x1 - x0 - 4) / step).max(1);
        let here = view
            .objects
            .iter()
            .filter(|(_, l)| matches!(l, ObjectLocation::Resting(at) if *at == r.name));
        for (i, (o, _)) in here.enumerate() {
            let i = i32::try_from(i).unwrap_or(i32::MAX);
            let (col, row) = (i % per_row, i / per_row);
            out.insert(
                o.clone(),
                (
                    x0.saturating_add(4 + col * step),
                    y0.saturating_add(4 + row.saturating_mul(step)),
                ),
            );
        }
    }
    out
}

/// Where the square of an object held by `gripper` is centred, pixels.
fn held_centre(view: &WorldView<'_>, layout: &Layout, gripper: &str) -> (f64, f64) {
    let grippers = &view.scene.embodiment.grippers;
    let side = if grippers.len() <= 1 {
        0.0
    } else if gripper == "left" {
        std::f64::consts::FRAC_PI_2
    } else if gripper == "right" {
        -std::f64::consts::FRAC_PI_2
    } else {
        // Further grippers spread evenly around the front.
        let i = grippers.iter().position(|g| g == gripper).unwrap_or(0) as f64;
        std::f64::consts::PI * (i / grippers.len() as f64 - 0.5)
    };
    let a = view.robot.theta + side;
    let r = robot_radius_px(layout);
    let (cx, cy) = layout.to_pixel(view.robot.x, view.robot.y);
    (cx + r * a.cos(), cy - r * a.sin())
}

fn robot_radius_px(layout: &Layout) -> f64 {
    (ROBOT_RADIUS * layout.scale).max(6.0)
}

/// Where an object is drawn in the head frame: the centre of its square,
/// pixels. `None` for an object that is lost or unknown.
#[must_use]
pub fn object_pixel(view: &WorldView<'_>, layout: &Layout, object: &str) -> Option<(i32, i32)> {
    match view.objects.get(object)? {
        ObjectLocation::Resting(_) => resting_squares(view, layout)
            .get(object)
            .map(|(x, y)| (x + OBJECT_PX / 2, y + OBJECT_PX / 2)),
        ObjectLocation::Held(g) => {
            let (x, y) = held_centre(view, layout, g);
            Some((x.floor() as i32, y.floor() as i32))
        }
        ObjectLocation::Lost => None,
    }
}

/// The head camera frame.
///
/// # Errors
/// A scene without drawable regions.
pub fn head(view: &WorldView<'_>) -> Result<Canvas> {
    let (w, h) = HEAD_SIZE;
    let layout = Layout::new(view.scene, w, h)?;
    let mut c = Canvas::new(w, h, FLOOR);
    for r in &view.scene.regions {
        let (x0, y0, x1, y1) = layout.rect(r.area.min, r.area.max);
        c.rect(x0, y0, x1, y1, region_colour(view.scene, &r.name));
    }
    for r in &view.scene.regions {
        let (x0, y0, x1, y1) = layout.rect(r.area.min, r.area.max);
        c.border(x0, y0, x1, y1, 1, OUTLINE);
    }
    for rec in &view.scene.receptacles {
        let open = view.flags.get(&rec.flag).copied().unwrap_or(rec.open);
        if open {
            continue;
        }
        if let Some(r) = view
            .scene
            .regions
            .iter()
            .find(|r| r.name == rec.reach_region())
        {
            let (x0, y0, x1, y1) = layout.rect(r.area.min, r.area.max);
            c.border(x0 + 1, y0 + 1, x1 - 1, y1 - 1, 2, CLOSED_RIM);
        }
    }
    for (o, (x, y)) in resting_squares(view, &layout) {
        c.rect(
            x,
            y,
            x + OBJECT_PX,
            y + OBJECT_PX,
            object_colour(view.scene, &o),
        );
    }
    let (cx, cy) = layout.to_pixel(view.robot.x, view.robot.y);
    let r = robot_radius_px(&layout);
    c.disc(cx, cy, r, ROBOT);
    let t = view.robot.theta;
    let dir = |a: f64, d: f64| (cx + d * a.cos(), cy - d * a.sin());
    c.triangle(
        [
            dir(t, r * 0.95),
            dir(t + 2.4, r * 0.45),
            dir(t - 2.4, r * 0.45),
        ],
        NOSE,
    );
    for (o, l) in view.objects {
        if let ObjectLocation::Held(g) = l {
            let (x, y) = held_centre(view, &layout, g);
            let (x, y) = (x.floor() as i32, y.floor() as i32);
            let half = OBJECT_PX / 2;
            c.rect(
                x - half,
                y - half,
                x + half,
                y + half,
                object_colour(view.scene, o),
            );
        }
    }
    Ok(c)
}

/// A wrist camera frame: the jaws `opening` apart (a fraction of the full
/// stroke, clamped to 0..=1) and the held object, if any, between them in
/// its colour ([`object_colour`]).
#[must_use]
pub fn wrist(held: Option<[u8; 3]>, opening: f64) -> Canvas {
    let (w, h) = WRIST_SIZE;
    let mut c = Canvas::new(w, h, FLOOR);
    let opening = if opening.is_finite() {
        opening.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let mid = (w / 2) as i32;
    let jaw_w = 14;
    let max_gap = f64::from(w) - 2.0 * f64::from(jaw_w) - 8.0;
    let gap = (opening * max_gap / 2.0).round() as i32;
    let top = (h / 4) as i32;
    c.rect(mid - gap - jaw_w, top, mid - gap, h as i32, JAW);
    c.rect(mid + gap, top, mid + gap + jaw_w, h as i32, JAW);
    if let Some(colour) = held {
        let half = gap.max(4);
        c.rect(mid - half, top + 10, mid + half, h as i32 - 10, colour);
    }
    c
}

/// PNG bytes of a frame.
///
/// # Errors
/// When the encoder refuses the frame (a size that does not match the
/// pixels).
pub fn encode_png(canvas: &Canvas) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, canvas.width, canvas.height);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let png = |what: &str| {
            let what = what.to_owned();
            move |source| Error::Png { what, source }
        };
        let mut writer = enc.write_header().map_err(png("writing the PNG header"))?;
        writer
            .write_image_data(&canvas.pixels)
            .map_err(png("writing the PNG image data"))?;
        writer.finish().map_err(png("finishing the PNG"))?;
    }
    Ok(out)
}

/// A frame as the WIT image of `camera`, PNG-encoded.
///
/// # Errors
/// As [`encode_png`].
pub fn image(camera: &str, canvas: &Canvas) -> Result<caps::Image> {
    Ok(caps::Image {
        camera: camera.to_owned(),
        width: canvas.width,
        height: canvas.height,
        encoding: caps::ImageEncoding::Png,
        data: encode_png(canvas).map_err(|e| Error::Frame {
            camera: camera.to_owned(),
            source: Box::new(e),
        })?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene() -> Scene {
        Scene::load("set-table-per-object").expect("built-in scene")
    }

    fn decode(bytes: &[u8]) -> Canvas {
        let decoder = png::Decoder::new(std::io::Cursor::new(bytes));
        let mut reader = decoder.read_info().expect("png header");
        let mut buf = vec![0; reader.output_buffer_size().expect("size")];
        let info = reader.next_frame(&mut buf).expect("png frame");
        assert_eq!(info.color_type, png::ColorType::Rgb);
        assert_eq!(info.bit_depth, png::BitDepth::Eight);
        buf.truncate(info.buffer_size());
        Canvas {
            width: info.width,
            height: info.height,
            pixels: buf,
        }
    }

    fn world(scene: &Scene) -> (BTreeMap<String, ObjectLocation>, BTreeMap<String, bool>) {
        let objects = scene
            .objects
            .iter()
            .filter_map(|o| {
                o.region
                    .clone()
                    .map(|r| (o.name.clone(), ObjectLocation::Resting(r)))
            })
            .collect();
        let flags = scene
            .receptacles
            .iter()
            .map(|r| (r.flag.clone(), r.open))
            .collect();
        (objects, flags)
    }

    fn png_of(view: &WorldView<'_>) -> Vec<u8> {
        encode_png(&head(view).expect("renders")).expect("encodes")
    }

    fn pixel(c: &Canvas, p: (f64, f64)) -> [u8; 3] {
        c.pixel(p.0.floor() as i32, p.1.floor() as i32)
            .expect("inside the frame")
    }

    #[test]
    fn objects_appear_in_their_region_in_their_colour() {
        let scene = scene();
        let (objects, flags) = world(&scene);
        let robot = scene.regions[0].goal;
        let view = WorldView {
            scene: &scene,
            objects: &objects,
            flags: &flags,
            robot,
        };
        let frame = decode(&png_of(&view));
        assert_eq!((frame.width, frame.height), HEAD_SIZE);
        let layout = Layout::new(&scene, frame.width, frame.height).expect("layout");
        for (object, region) in [("yogurt", "fridge"), ("spoon", "drawer")] {
            let (x, y) = object_pixel(&view, &layout, object).expect("drawn");
            assert_eq!(
                frame.pixel(x, y),
                Some(object_colour(&scene, object)),
                "{object}"
            );
            // The square lies inside its region's rectangle.
            let r = scene
                .regions
                .iter()
                .find(|r| r.name == region)
                .expect("region");
            let (x0, y0) = layout.to_pixel(r.area.min[0], r.area.max[1]);
            let (x1, y1) = layout.to_pixel(r.area.max[0], r.area.min[1]);
            assert!(
                (x0..x1).contains(&f64::from(x)) && (y0..y1).contains(&f64::from(y)),
                "{object} at ({x}, {y}) is outside the {region} ({x0}..{x1}, {y0}..{y1})"
            );
        }
        // An empty region shows its own colour at its goal, and the floor
        // outside every region is the floor.
        let table = &scene.regions[1];
        assert_eq!(table.name, "fridge-front");
        assert_eq!(
            pixel(&frame, layout.to_pixel(table.goal.x, table.goal.y)),
            region_colour(&scene, "fridge-front")
        );
        assert_eq!(frame.pixel(1, 1), Some(FLOOR));
    }

    #[test]
    fn the_robot_marker_sits_at_its_pose_and_points_its_way() {
        let scene = scene();
        let (objects, flags) = world(&scene);
        let goal = scene
            .regions
            .iter()
            .find(|r| r.name == "drawer-front")
            .expect("region")
            .goal;
        let layout = Layout::new(&scene, HEAD_SIZE.0, HEAD_SIZE.1).expect("layout");
        let r = robot_radius_px(&layout);
        for theta in [0.0, 1.2, -2.5, std::f64::consts::PI] {
            let robot = Pose2d { theta, ..goal };
            let view = WorldView {
                scene: &scene,
                objects: &objects,
                flags: &flags,
                robot,
            };
            let frame = decode(&png_of(&view));
            let (cx, cy) = layout.to_pixel(robot.x, robot.y);
            let at = |a: f64, d: f64| (cx + d * a.cos(), cy - d * a.sin());
            assert_eq!(pixel(&frame, at(theta, 0.7 * r)), NOSE, "nose at {theta}");
            assert_eq!(
                pixel(&frame, at(theta + std::f64::consts::PI, 0.7 * r)),
                ROBOT,
                "tail at {theta}"
            );
            assert_eq!(
                pixel(&frame, at(theta + std::f64::consts::PI, 1.5 * r)),
                region_colour(&scene, "drawer-front"),
                "outside the body at {theta}"
            );
        }
    }

    #[test]
    fn held_objects_ride_on_the_robot_and_closed_receptacles_have_a_rim() {
        let scene = scene();
        let (mut objects, mut flags) = world(&scene);
        let layout = Layout::new(&scene, HEAD_SIZE.0, HEAD_SIZE.1).expect("layout");
        let fridge = scene
            .regions
            .iter()
            .find(|r| r.name == "fridge")
            .expect("region");
        let robot = fridge.goal;
        let view = WorldView {
            scene: &scene,
            objects: &objects,
            flags: &flags,
            robot,
        };
        let (x0, y0, _, _) = layout.rect(fridge.area.min, fridge.area.max);
        let closed = head(&view).expect("renders");
        assert_eq!(closed.pixel(x0 + 2, y0 + 10), Some(CLOSED_RIM));
        flags.insert("fridge-open".to_owned(), true);
        objects.insert(
            "yogurt".to_owned(),
            ObjectLocation::Held("right".to_owned()),
        );
        let view = WorldView {
            scene: &scene,
            objects: &objects,
            flags: &flags,
            robot,
        };
        let open = head(&view).expect("renders");
        assert_eq!(
            open.pixel(x0 + 2, y0 + 10),
            Some(region_colour(&scene, "fridge")),
            "the rim goes when the fridge opens"
        );
        let (x, y) = object_pixel(&view, &layout, "yogurt").expect("drawn");
        assert_eq!(open.pixel(x, y), Some(object_colour(&scene, "yogurt")));
        // Single gripper: in front of the robot, on its rim.
        let (cx, cy) = layout.to_pixel(robot.x, robot.y);
        let dist = (f64::from(x) + 0.5 - cx).hypot(f64::from(y) + 0.5 - cy);
        assert!(
            (dist - robot_radius_px(&layout)).abs() < 1.5,
            "{dist} px from the centre"
        );
        // Lost objects are not drawn anywhere.
        objects.insert("yogurt".to_owned(), ObjectLocation::Lost);
        let view = WorldView {
            scene: &scene,
            objects: &objects,
            flags: &flags,
            robot,
        };
        assert_eq!(object_pixel(&view, &layout, "yogurt"), None);
        let lost = head(&view).expect("renders");
        let yogurt = object_colour(&scene, "yogurt");
        assert!(
            lost.pixels.chunks(3).all(|p| p != yogurt),
            "a lost object is still drawn"
        );
    }

    #[test]
    fn frames_are_deterministic_and_follow_the_state() {
        let scene = scene();
        let (objects, flags) = world(&scene);
        let robot = scene.regions[0].goal;
        let view = WorldView {
            scene: &scene,
            objects: &objects,
            flags: &flags,
            robot,
        };
        let a = png_of(&view);
        assert_eq!(a, png_of(&view));
        assert_eq!(&a[..8], b"\x89PNG\r\n\x1a\n");
        let moved = WorldView {
            robot: Pose2d {
                x: robot.x + 0.5,
                ..robot
            },
            ..view
        };
        assert_ne!(a, png_of(&moved));
    }

    #[test]
    fn wrist_frames_show_the_jaws_and_what_they_hold() {
        let cup = object_colour(&scene(), "yogurt");
        let empty = decode(&encode_png(&wrist(None, 1.0)).expect("encodes"));
        assert_eq!((empty.width, empty.height), WRIST_SIZE);
        let mid = (WRIST_SIZE.0 / 2) as i32;
        let low = WRIST_SIZE.1 as i32 - 20;
        assert_eq!(empty.pixel(mid, low), Some(FLOOR));
        let holding = wrist(Some(cup), 0.3);
        assert_eq!(holding.pixel(mid, low), Some(cup));
        let closed = wrist(None, 0.0);
        assert_eq!(closed.pixel(mid, low), Some(JAW));
        assert_eq!(wrist(None, f64::NAN), closed);
    }

    #[test]
    fn a_scene_without_regions_is_refused_by_name() {
        let mut scene = scene();
        scene.regions.clear();
        let err = Layout::new(&scene, 320, 240).unwrap_err().to_string();
        assert!(err.contains("set-table-per-object"), "{err}");
    }

    #[test]
    fn colours_are_stable_and_distinct_from_the_markers() {
        for name in ["cobot-magic-kitchen", "tidy-house-per-object"] {
            let scene = Scene::load(name).expect("built-in scene");
            let colours: Vec<[u8; 3]> = scene
                .objects
                .iter()
                .map(|o| object_colour(&scene, &o.name))
                .collect();
            for (i, c) in colours.iter().enumerate() {
                assert_eq!(*c, object_colour(&scene, &scene.objects[i].name));
                for d in &colours[i + 1..] {
                    let far = c.iter().zip(d).map(|(a, b)| a.abs_diff(*b)).max();
                    assert!(far > Some(40), "{name}: {c:?} and {d:?} look alike");
                }
                for marker in [FLOOR, OUTLINE, ROBOT, NOSE, JAW, CLOSED_RIM] {
                    assert_ne!(*c, marker, "{name}");
                }
                for r in &scene.regions {
                    assert_ne!(*c, region_colour(&scene, &r.name), "{name}");
                }
            }
        }
        let scene = scene();
        assert_eq!(
            object_colour(&scene, "ghost"),
            object_colour(&scene, "ghost")
        );
    }
}
