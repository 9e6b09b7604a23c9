//! The examples that check their own output, run as tests: `gpu_skin_and_draw` skins two
//! characters on the GPU and draws the output buffer in place, then checks its picture.
//!
//! Needs the `wgpu` feature; skips without a GPU adapter unless `SINEW_REQUIRE_GPU=1`.
#![cfg(feature = "wgpu")]

#[path = "../examples/gpu_skin_and_draw.rs"]
#[allow(dead_code)] // its `main`
mod gpu_skin_and_draw;

#[test]
fn gpu_skin_and_draw_draws_both_characters_in_place() {
    match gpu_skin_and_draw::run().unwrap() {
        Some(covered) => assert!(covered.iter().all(|&n| n > 0), "{covered:?}"),
        None => {
            assert_ne!(
                std::env::var("SINEW_REQUIRE_GPU").as_deref(),
                Ok("1"),
                "no GPU adapter but SINEW_REQUIRE_GPU=1"
            );
            eprintln!("skipping: no GPU adapter");
        }
    }
}
