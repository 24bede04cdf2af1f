//! A skill that reports, as measurements, what WASI lets it see and do:
//! environment variables, arguments, files, sockets, the clocks, a sleep.
//! The host must give it nothing but the robot's clock.

use std::time::{Duration, Instant, SystemTime};

use momastage_sdk::prelude::*;

#[derive(Default)]
struct Probe;

fn flag(b: bool) -> f64 {
    if b { 1.0 } else { 0.0 }
}

impl Skill for Probe {
    fn describe(&mut self, _scene: &SceneContext) -> Result<Vec<SkillNode>, String> {
        Ok(vec![
            node::action("probe", "look around the sandbox")
                .budget_ms(5_000)
                .build(),
            node::action("oversleep", "sleep far past the time budget")
                .budget_ms(100)
                .build(),
        ])
    }

    fn execute(&mut self, node: &SkillId, _args: &Args) -> Outcome {
        if node.as_str() == "oversleep" {
            std::thread::sleep(Duration::from_secs(3_600));
            return Ok(Success::new("woke up"));
        }
        let env = std::env::vars_os().count();
        let args = std::env::args_os().count();
        let read_root = std::fs::read_dir("/").is_ok();
        let read_dot = std::fs::read_dir(".").is_ok();
        let open_file = std::fs::File::open("/etc/passwd").is_ok();
        let write_file = std::fs::write("escape.txt", b"x").is_ok();
        let connect = std::net::TcpStream::connect("127.0.0.1:80").is_ok();
        let bind = std::net::TcpListener::bind("127.0.0.1:0").is_ok();
        let wall = SystemTime::now()
            .duration_since(SystemTime::UNIX_EPOCH)
            .map_or(-1.0, |d| d.as_secs_f64());
        let t0 = Instant::now();
        std::thread::sleep(Duration::from_millis(250));
        let slept = t0.elapsed().as_secs_f64() * 1000.0;
        Ok(Success::new("probed")
            .observed("env-vars", env as f64, "")
            .observed("args", args as f64, "")
            .observed("read-root", flag(read_root), "")
            .observed("read-dot", flag(read_dot), "")
            .observed("open-file", flag(open_file), "")
            .observed("write-file", flag(write_file), "")
            .observed("tcp-connect", flag(connect), "")
            .observed("tcp-bind", flag(bind), "")
            .observed("wall-clock", wall, "s")
            .observed("slept", slept, "ms"))
    }
}

momastage_sdk::export_skill!(Probe);
