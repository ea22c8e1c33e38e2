//! Verilates `rtl/can/can_tx.v` through vl-bind (crates/vl-bind): the port structs and the C++ shim are generated
//! from Verilator's model header into `$OUT_DIR/can_tx.rs` and the static library `can_tx_verilated`. One
//! untraced model at C++ -O3 (the soak runs ~1e8 cycles); port suffixes (`_i`/`_o`) stripped, so that the
//! generated fields have the names of `CanInputs`/`CanOutputs` (crates/can-bus/src/node.rs).

use std::env;
use std::path::PathBuf;

use vl_bind::{Build, Model, Verilator};

fn fail(msg: &str) -> ! {
    eprintln!("\nerror: {msg}\n");
    panic!("{msg}");
}

fn main() {
    let manifest = PathBuf::from(env::var("CARGO_MANIFEST_DIR").unwrap());
    let src = manifest.join("../../rtl/can/can_tx.v").canonicalize().expect("rtl/can/can_tx.v");
    let v = Verilator::find().unwrap_or_else(|e| fail(&e.to_string()));
    let mut b = Build::new(v);
    b.model(
        Model::new("can_tx", "can_tx")
            .file(&src)
            .verilator_args(["-O3", "--x-assign", "fast", "--x-initial", "fast", "--no-timing", "-Wno-fatal"])
            .clock("clk_i")
            .reset("rst_i")
            .strip_port_suffixes()
            .cpp_opt_level(3),
    );
    b.compile("can_tx_verilated").unwrap_or_else(|e| fail(&e.to_string()));
}
