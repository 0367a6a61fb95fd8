//! The example programs link libtorch through hrl-learn: put its library directory into their
//! rpath (hrl-learn's build script hands it over as `DEP_HRL_LEARN_LIBTORCH_LIB`).

fn main() {
    if let Ok(lib) = std::env::var("DEP_HRL_LEARN_LIBTORCH_LIB") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{lib}");
    }
    if std::env::var("DEP_HRL_LEARN_CUDA").is_ok_and(|v| v == "1") {
        println!("cargo:rustc-link-arg=-Wl,--no-as-needed,-ltorch_cuda,--as-needed");
    }
}
