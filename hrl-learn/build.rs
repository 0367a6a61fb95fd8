//! Puts libtorch's library directory into the rpath of this package's binaries (tests,
//! examples, benches): torch-sys links libtorch but adds no rpath, so without this the test
//! binaries fail with "libtorch_cpu.so: cannot open shared object file".
//! Crates that depend on hrl-learn get the directory as `DEP_HRL_LEARN_LIBTORCH_LIB`.

fn main() {
    println!("cargo:rerun-if-env-changed=DEP_TCH_LIBTORCH_LIB");
    println!("cargo:rerun-if-env-changed=HRL_TORCH_CUDA");
    if let Ok(lib) = std::env::var("DEP_TCH_LIBTORCH_LIB") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{lib}");
        println!("cargo:libtorch_lib={lib}");
    }
    // The linker drops libtorch_cuda.so (nothing references it directly) unless told otherwise;
    // CUDA users set HRL_TORCH_CUDA=1 (xtask does so with `--cuda`).
    if std::env::var("HRL_TORCH_CUDA").is_ok_and(|v| v == "1") {
        println!("cargo:rustc-link-arg=-Wl,--no-as-needed,-ltorch_cuda,--as-needed");
        println!("cargo:cuda=1");
    }
}
