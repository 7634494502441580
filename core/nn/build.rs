//! Enables the AVX-512 GEMM kernel in `src/gemm/kernels/avx512.rs` on toolchains that have the AVX-512
//! intrinsics (Rust 1.89+); older toolchains (the MSRV is 1.85) build the portable path.

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rustc-check-cfg=cfg(rlshap_avx512)");
    let arch = std::env::var("CARGO_CFG_TARGET_ARCH").unwrap_or_default();
    if arch != "x86_64" {
        return;
    }
    match autocfg::AutoCfg::new() {
        Ok(ac) => {
            if ac.probe_rustc_version(1, 89) {
                println!("cargo:rustc-cfg=rlshap_avx512");
            }
        }
        Err(e) => println!("cargo:warning=rlshap-nn: no AVX-512 GEMM ({e})"),
    }
}
