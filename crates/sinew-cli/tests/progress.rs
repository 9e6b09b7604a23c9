//! Progress bars: `sinew bench` draws one on a terminal (a pseudo-terminal made by
//! util-linux's `script`), none when standard error is a pipe, none with `--quiet`.

use std::process::Command;

const BAR: &str = "bench: frames [";

fn bench_args() -> [&'static str; 5] {
    ["bench", "--frames", "12", "--instances", "4"]
}

/// Runs the `sinew` command line `args` on a pseudo-terminal; `None` when `script` is missing.
fn on_a_terminal(args: &[&str]) -> Option<String> {
    let line = std::iter::once(env!("CARGO_BIN_EXE_sinew"))
        .chain(args.iter().copied())
        .collect::<Vec<_>>()
        .join(" ");
    let output = Command::new("script")
        .args(["-qec", &line, "/dev/null"])
        .output()
        .ok()?;
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    Some(String::from_utf8_lossy(&output.stdout).into_owned())
}

#[test]
fn a_bar_on_a_terminal_only() {
    let piped = Command::new(env!("CARGO_BIN_EXE_sinew"))
        .args(bench_args())
        .output()
        .unwrap();
    assert!(piped.status.success());
    assert!(!String::from_utf8_lossy(&piped.stderr).contains(BAR));
    assert!(!String::from_utf8_lossy(&piped.stdout).contains(BAR));

    let Some(shown) = on_a_terminal(&bench_args()) else {
        eprintln!("skipping the terminal half: no `script` (util-linux) here");
        return;
    };
    assert!(
        shown.contains(BAR),
        "no progress bar on a terminal:\n{shown}"
    );
    // The report itself is still printed, the bar cleared before it.
    assert!(shown.contains("frame"), "{shown}");

    let mut quiet = vec!["--quiet"];
    quiet.extend(bench_args());
    let hidden = on_a_terminal(&quiet).unwrap();
    assert!(!hidden.contains(BAR), "--quiet drew a bar:\n{hidden}");
}
