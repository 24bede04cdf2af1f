//! A WASI command: a valid component of the wrong world. The host must
//! refuse it with a message naming what it exports.

fn main() {
    println!("this component is not a MoMaStage plugin");
}
