//! sinew's loader against the `gltf` crate (1.4) on the same files: load time, peak memory,
//! and what each does with hostile input. The figures are in `docs/ARCHITECTURE.md`, "Why the
//! loader reads the JSON itself".
//!
//! ```text
//! cargo build --release -p sinew-gltf --features gltf --example gltf_crate_compare
//! B=target/release/examples/gltf_crate_compare
//! WAYS=sinew $B time FILE [RUNS]   # median wall time of the ways listed (default: all,
//!                                  # interleaved; one way a process keeps each way's
//!                                  # allocator state from disturbing the next)
//! $B mem WAY FILE [WARM]  # peak resident memory that one load of WAY adds (run each fresh;
//!                         # WARM, a tiny file loaded the same way first, pages the code in)
//! $B hostile FILE         # what the gltf crate and sinew each do with the file
//! ```
//!
//! Ways: `sinew` (`GltfAsset::from_slice`: validation, every accessor decoded, images kept
//! encoded), `sinew-from-gltf` (`gltf::Gltf::from_slice` then `GltfAsset::from_gltf`),
//! `gltf-parse` (`gltf::Gltf::from_slice`: GLB and JSON only), `gltf-decode`
//! (`gltf::Gltf::from_slice`, `gltf::import_buffers` and every accessor read into `Vec`s
//! through the crate's readers: the work sinew's loader does), `gltf-import` (`gltf::import`:
//! file, buffers, and every image decoded to pixels).

use std::path::Path;
use std::time::Instant;

use sinew_gltf::{GltfAsset, LoadOptions};

const WAYS: [&str; 5] = [
    "sinew",
    "sinew-from-gltf",
    "gltf-parse",
    "gltf-decode",
    "gltf-import",
];

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.iter().map(String::as_str).collect::<Vec<_>>()[..] {
        ["time", file] => time(Path::new(file), 31),
        ["time", file, runs] => time(Path::new(file), runs.parse().expect("RUNS")),
        ["mem", way, file] => mem(way, Path::new(file), None),
        ["mem", way, file, warm] => mem(way, Path::new(file), Some(Path::new(warm))),
        ["hostile", file] => hostile(Path::new(file)),
        _ => {
            eprintln!("usage: time FILE [RUNS] | mem WAY FILE | hostile FILE");
            std::process::exit(2);
        }
    }
}

/// What a way loaded (kept alive by its owner) and a count that depends on it, or why not.
type Loaded = Result<(Box<dyn std::any::Any>, usize), String>;

/// Loads `path` the given way and returns something that owns the result (so that `mem`
/// measures it alive) and a count that depends on every decoded element.
fn load(way: &str, path: &Path) -> Loaded {
    let bytes = std::fs::read(path).map_err(|e| e.to_string())?;
    let base = path.parent().unwrap_or(Path::new("."));
    let options = LoadOptions {
        base_dir: Some(base.to_path_buf()),
        ..LoadOptions::default()
    };
    match way {
        "sinew" => {
            let asset = GltfAsset::from_slice(&bytes, &options).map_err(|e| e.to_string())?;
            let n = asset.meshes.len() + asset.animations.len();
            Ok((Box::new(asset), n))
        }
        "sinew-from-gltf" => {
            let parsed = gltf::Gltf::from_slice(&bytes).map_err(|e| e.to_string())?;
            let asset = GltfAsset::from_gltf(&parsed, &options).map_err(|e| e.to_string())?;
            let n = asset.meshes.len() + asset.animations.len();
            Ok((Box::new(asset), n))
        }
        "gltf-parse" => {
            let parsed = gltf::Gltf::from_slice(&bytes).map_err(|e| e.to_string())?;
            let n = parsed.document.nodes().len();
            Ok((Box::new(parsed), n))
        }
        "gltf-decode" => {
            let gltf::Gltf { document, blob } =
                gltf::Gltf::from_slice(&bytes).map_err(|e| e.to_string())?;
            let buffers =
                gltf::import_buffers(&document, Some(base), blob).map_err(|e| e.to_string())?;
            let decoded = read_everything(&document, &buffers);
            let n = decoded.len();
            Ok((Box::new((document, buffers, decoded)), n))
        }
        "gltf-import" => {
            let imported = gltf::import(path).map_err(|e| e.to_string())?;
            let n = imported.2.len() + imported.0.nodes().len();
            Ok((Box::new(imported), n))
        }
        _ => Err(format!("unknown way {way}; ways: {WAYS:?}")),
    }
}

/// Every accessor a mesh, skin or animation uses, read into `Vec`s through the `gltf`
/// crate's readers, as an engine on the `gltf` crate does: what sinew's loader decodes.
fn read_everything(document: &gltf::Document, buffers: &[gltf::buffer::Data]) -> Vec<Vec<f32>> {
    let get = |b: gltf::Buffer| buffers.get(b.index()).map(|d| &d.0[..]);
    let mut out: Vec<Vec<f32>> = Vec::new();
    for mesh in document.meshes() {
        for primitive in mesh.primitives() {
            let r = primitive.reader(get);
            if let Some(p) = r.read_positions() {
                out.push(p.flatten().collect());
            }
            if let Some(n) = r.read_normals() {
                out.push(n.flatten().collect());
            }
            if let Some(t) = r.read_tangents() {
                out.push(t.flatten().collect());
            }
            for set in 0.. {
                let Some(uv) = r.read_tex_coords(set) else {
                    break;
                };
                out.push(uv.into_f32().flatten().collect());
            }
            for set in 0.. {
                let Some(c) = r.read_colors(set) else { break };
                out.push(c.into_rgba_f32().flatten().collect());
            }
            for set in 0.. {
                let (Some(j), Some(w)) = (r.read_joints(set), r.read_weights(set)) else {
                    break;
                };
                out.push(j.into_u16().flatten().map(f32::from).collect());
                out.push(w.into_f32().flatten().collect());
            }
            if let Some(i) = r.read_indices() {
                out.push(i.into_u32().map(|i| i as f32).collect());
            }
            for (p, n, t) in r.read_morph_targets() {
                out.push(p.into_iter().flatten().flatten().collect());
                out.push(n.into_iter().flatten().flatten().collect());
                out.push(t.into_iter().flatten().flatten().collect());
            }
        }
    }
    for skin in document.skins() {
        if let Some(m) = skin.reader(get).read_inverse_bind_matrices() {
            out.push(m.flatten().flatten().collect());
        }
    }
    for animation in document.animations() {
        for channel in animation.channels() {
            let r = channel.reader(get);
            if let Some(i) = r.read_inputs() {
                out.push(i.collect());
            }
            use gltf::animation::util::ReadOutputs;
            match r.read_outputs() {
                Some(ReadOutputs::Translations(t)) => out.push(t.flatten().collect()),
                Some(ReadOutputs::Rotations(q)) => out.push(q.into_f32().flatten().collect()),
                Some(ReadOutputs::Scales(s)) => out.push(s.flatten().collect()),
                Some(ReadOutputs::MorphTargetWeights(w)) => out.push(w.into_f32().collect()),
                None => {}
            }
        }
    }
    out
}

fn time(path: &Path, runs: usize) {
    // `WAYS=sinew,gltf-parse` times only those.
    let chosen = std::env::var("WAYS").ok();
    let ways: Vec<&str> = match &chosen {
        Some(list) => list.split(',').collect(),
        None => WAYS.to_vec(),
    };
    let mut samples: Vec<Vec<f64>> = vec![Vec::new(); ways.len()];
    for round in 0..runs + 3 {
        for (i, way) in ways.iter().enumerate() {
            let start = Instant::now();
            let result = load(way, path);
            let elapsed = start.elapsed().as_secs_f64();
            drop(std::hint::black_box(result));
            if round >= 3 {
                samples[i].push(elapsed); // the first three rounds warm the caches
            }
        }
    }
    print!("{}", path.display());
    for (way, s) in ways.iter().zip(&mut samples) {
        s.sort_by(f64::total_cmp);
        let ok = load(way, path).is_ok();
        let median = s[s.len() / 2] * 1e6;
        if ok {
            print!("\t{way} {median:.0} µs");
        } else {
            print!("\t{way} refused");
        }
    }
    println!();
}

/// The process's peak resident set (`VmHWM`), in KiB.
fn peak_kib() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").expect("Linux /proc");
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .expect("VmHWM")
}

fn mem(way: &str, path: &Path, warm: Option<&Path>) {
    // Code pages count in the resident set too: a tiny file loaded first the same way
    // brings them in, so that the difference is the data's.
    if let Some(warm) = warm {
        drop(load(way, warm));
    }
    // The file itself is read inside `load`; its size is part of every way's peak.
    let before = peak_kib();
    let result = load(way, path);
    let after = peak_kib();
    match &result {
        Ok((_, n)) => println!(
            "{}\t{way}\t+{} KiB peak resident ({n})",
            path.display(),
            after - before
        ),
        Err(e) => println!("{}\t{way}\trefused: {e}", path.display()),
    }
}

fn hostile(path: &Path) {
    std::panic::set_hook(Box::new(|info| {
        let message = info
            .payload()
            .downcast_ref::<String>()
            .cloned()
            .or_else(|| info.payload().downcast_ref::<&str>().map(|s| s.to_string()))
            .unwrap_or_default();
        let at = info.location().map(|l| l.to_string()).unwrap_or_default();
        eprintln!("PANIC {message} at {at}");
    }));
    let name = path.file_name().unwrap().to_string_lossy();
    let show = |r: std::thread::Result<Loaded>| match r {
        Ok(Ok(_)) => "ok".to_string(),
        Ok(Err(e)) => format!("error: {e}"),
        Err(_) => "PANICKED".to_string(),
    };
    for way in ["sinew", "gltf-parse", "gltf-decode", "gltf-import"] {
        let r = std::panic::catch_unwind(|| load(way, path));
        println!("{name}\t{way}\t{}", show(r));
    }
}
