//! [`Generator`]: glTF documents of valid shape and hostile values, built from the fuzzer's
//! bytes for the `structured` target. This file: the generator, its value helpers and the
//! file containers; `elements.rs`: the document's elements (accessors, meshes, the node
//! hierarchy, skins, animations, materials and cameras).

use arbitrary::Unstructured;
use serde_json::{json, Map, Value};

mod elements;

/// A generated file: the `.gltf`/`.glb` bytes and the buffer the resolver serves.
pub struct Generated {
    /// The file.
    pub file: Vec<u8>,
    /// What the resolver returns for every external URI (also buffer 0's data).
    pub bin: Vec<u8>,
    /// One value in `rarity` was made hostile.
    pub rarity: u32,
}

/// Builds glTF documents whose shape is right (the properties the spec names, in the types it
/// gives, mostly) and whose values are chosen to be hostile: indices in and just out of range,
/// counts, offsets and strides near the limits of `u32`/`u64`/`f64` integers, URIs with any
/// Unicode, extreme and non-finite-after-rounding floats, and deep, wide or cyclic hierarchies.
///
/// How often a value is hostile is chosen once per document (from about one value in 200 to
/// one in 3), so that some documents are nearly valid and reach animation, propagation and
/// skinning while others probe the validation; references to accessors are mostly to ones of
/// the type their use needs (a `SCALAR` `FLOAT` input, a `VEC4` joints accessor, …).
pub struct Generator<'a, 'b> {
    u: &'b mut Unstructured<'a>,
    /// A value is hostile with probability 1 / `rarity`.
    rarity: u32,
    /// The accessors' types and component types, as generated.
    kinds: Vec<(&'static str, u64)>,
    /// The count most accessors get, so that a primitive's attributes agree.
    common_count: u64,
    buffers: usize,
    views: usize,
    accessors: usize,
    meshes: usize,
    nodes: usize,
    skins: usize,
    materials: usize,
    textures: usize,
    images: usize,
    samplers: usize,
    cameras: usize,
    lights: usize,
}

type G<T> = arbitrary::Result<T>;

/// What a use of an accessor needs: element types and component types.
type Want = (&'static [&'static str], &'static [u64]);
const TIMES: Want = (&["SCALAR"], &[5126]);
const VEC3_FLOAT: Want = (&["VEC3"], &[5126]);
const VEC4_FLOAT: Want = (&["VEC4"], &[5126]);
const JOINTS: Want = (&["VEC4"], &[5121, 5123]);
const INDICES: Want = (&["SCALAR"], &[5121, 5123, 5125]);
const MATRICES: Want = (&["MAT4"], &[5126]);
const WEIGHTS: Want = (&["SCALAR"], &[5126]);
const TEXCOORDS: Want = (&["VEC2"], &[5126]);

impl<'a, 'b> Generator<'a, 'b> {
    /// One document from `u`.
    pub fn generate(u: &'b mut Unstructured<'a>) -> G<Generated> {
        let rarity = *u.choose(&[100_000u32, 1000, 200, 40, 8])?;
        let mut g = Generator {
            rarity,
            kinds: Vec::new(),
            common_count: u.int_in_range(1..=8)?,
            buffers: 1 + usize::from(u.ratio(1, 4)?),
            views: u.int_in_range(1..=8)?,
            accessors: u.int_in_range(7..=16)?,
            meshes: u.int_in_range(0..=3)?,
            nodes: 0,
            skins: u.int_in_range(0..=2)?,
            materials: u.int_in_range(0..=2)?,
            textures: u.int_in_range(0..=2)?,
            images: u.int_in_range(0..=2)?,
            samplers: u.int_in_range(0..=1)?,
            cameras: u.int_in_range(0..=1)?,
            lights: u.int_in_range(0..=1)?,
            u,
        };
        g.nodes = match g.u.int_in_range(0..=9)? {
            0 => g.u.int_in_range(500..=3000)?,
            1 => 0,
            _ => g.u.int_in_range(1..=12)?,
        };
        let bin = g.bin()?;
        let glb = g.u.ratio(1, 3)?;
        let doc = g.document(&bin, glb)?;
        let text = serde_json::to_vec(&doc).expect("a Value serializes");
        let file = if glb { glb_file(&text, &bin) } else { text };
        Ok(Generated {
            file,
            bin,
            rarity: g.rarity,
        })
    }

    fn pick<T: Clone>(&mut self, items: &[T]) -> G<T> {
        Ok(self.u.choose(items)?.clone())
    }

    /// Whether this value is hostile.
    fn rare(&mut self) -> G<bool> {
        self.u.ratio(1, self.rarity)
    }

    /// Runs of four-byte words, each run one kind: increasing floats (valid keyframe times),
    /// small floats, unit quaternions, joint indices, weights, extremes, or raw bytes.
    fn bin(&mut self) -> G<Vec<u8>> {
        let words = self.u.int_in_range(64..=512)?;
        let mut out = Vec::with_capacity(words * 4);
        let mut k = 0usize;
        while k < words {
            let run = self.u.int_in_range(4..=48)?.min(words - k);
            let kind = self.u.int_in_range(0..=7)?;
            for r in 0..run {
                let word: [u8; 4] = match kind {
                    0 | 1 => ((k + r) as f32 * 0.25).to_le_bytes(),
                    2 => self
                        .pick(&[0.0f32, 1.0, -1.0, 0.5, 2.0, -0.0, 1e-3])?
                        .to_le_bytes(),
                    3 => [0.0f32, 0.0, 0.0, 1.0][r % 4].to_le_bytes(),
                    4 => [
                        self.u.int_in_range(0..=3)?,
                        self.u.int_in_range(0..=3)?,
                        self.u.int_in_range(0..=3)?,
                        self.u.int_in_range(0..=3)?,
                    ],
                    5 => [1.0f32, 0.0, 0.0, 0.0][r % 4].to_le_bytes(),
                    6 => self
                        .pick(&[
                            f32::NAN,
                            f32::INFINITY,
                            f32::MAX,
                            f32::MIN_POSITIVE,
                            1e-45,
                            -1e30,
                        ])?
                        .to_le_bytes(),
                    _ => self.u.arbitrary()?,
                };
                out.extend_from_slice(&word);
            }
            k += run;
        }
        Ok(out)
    }

    /// An index into an array of `len`: mostly in range, else just past it, huge, negative,
    /// fractional or of the wrong JSON type.
    fn index(&mut self, len: usize) -> G<Value> {
        if len > 0 && !self.rare()? {
            return Ok(json!(self.u.int_in_range(0..=len - 1)?));
        }
        Ok(match self.u.int_in_range(0..=8)? {
            0 => json!(len),
            1 => json!(len + 1),
            2 => json!(u64::MAX),
            3 => json!(-1),
            4 => json!(1.5),
            5 => json!(u32::MAX as u64 + 1),
            6 => json!(9_007_199_254_740_993u64),
            7 => json!("0"),
            _ => json!(1e300),
        })
    }

    /// An accessor index, mostly of one that fits `want`.
    fn accessor_index(&mut self, want: Want) -> G<Value> {
        let fitting: Vec<usize> = (0..self.kinds.len())
            .filter(|&i| want.0.contains(&self.kinds[i].0) && want.1.contains(&self.kinds[i].1))
            .collect();
        if !fitting.is_empty() && !self.rare()? {
            return Ok(json!(self.pick(&fitting)?));
        }
        self.index(self.accessors)
    }

    /// Half the time, `obj[key]` = an index into an array of `len` (when `len` is 0, only as
    /// a hostile value).
    fn opt_index(&mut self, obj: &mut Map<String, Value>, key: &str, len: usize) -> G<()> {
        let insert = if len == 0 {
            self.rare()?
        } else {
            self.u.ratio(1, 2)?
        };
        if insert {
            obj.insert(key.into(), self.index(len)?);
        }
        Ok(())
    }

    /// A count: mostly small, else 0 or sizes whose products overflow.
    fn count(&mut self) -> G<Value> {
        if !self.rare()? {
            return Ok(json!(self.u.int_in_range(1..=8u64)?));
        }
        Ok(json!(self.pick(&[
            0u64,
            2,
            255,
            65_536,
            1 << 31,
            u32::MAX as u64,
            1 << 32,
            (1 << 53) - 1,
            1 << 61,
            2_000_000_000_000_000_000,
            u64::MAX / 3,
            u64::MAX,
        ])?))
    }

    /// A byte offset: mostly a small multiple of 4, else odd or huge.
    fn bytes(&mut self) -> G<Value> {
        if !self.rare()? {
            return Ok(json!(4 * self.u.int_in_range(0..=16u64)?));
        }
        Ok(json!(self.pick(&[
            1u64,
            3,
            641,
            u32::MAX as u64,
            1 << 32,
            (1 << 53) - 1,
            u64::MAX - 3,
            u64::MAX,
        ])?))
    }

    /// A number for a float property: mostly ordinary, else extreme.
    fn float(&mut self) -> G<Value> {
        if !self.rare()? {
            return Ok(json!(self.pick(&[0.0, 1.0, -1.0, 0.5, 2.0, 0.75, 10.0])?));
        }
        Ok(json!(self.pick(&[
            3.402_823_5e38,
            3.5e38,
            1e308,
            -1e308,
            1e-45,
            1e-310,
            -0.0,
            f64::MIN_POSITIVE,
        ])?))
    }

    /// `n` numbers (another count when hostile).
    fn floats(&mut self, n: usize) -> G<Value> {
        let n = if self.rare()? {
            self.u.int_in_range(0..=n + 2)?
        } else {
            n
        };
        (0..n)
            .map(|_| self.float())
            .collect::<G<Vec<_>>>()
            .map(Value::Array)
    }

    /// A URI: a data URI of the buffer, a relative file name (the resolver serves the buffer),
    /// or a hostile one (any Unicode, escapes, absolute paths, bad percent-encoding).
    fn uri(&mut self, bin: &[u8]) -> G<Value> {
        if !self.rare()? {
            return Ok(json!(match self.u.int_in_range(0..=3)? {
                0 | 1 => data_uri(bin),
                _ => self
                    .pick(&[
                        "a.bin",
                        "模型.bin",
                        "abcdé.bin",
                        "dir/../a.bin",
                        "a%20b.bin"
                    ])?
                    .to_owned(),
            }));
        }
        Ok(json!(match self.u.int_in_range(0..=1)? {
            0 => self
                .pick(&[
                    "../a.bin",
                    "/etc/passwd",
                    "file:///dev/zero",
                    "C:\\a.bin",
                    "%FF.bin",
                    "%2e%2e/a.bin",
                    "a%00.bin",
                    "http://example.com/a.bin",
                    "data:",
                    "data:;base64,@@",
                    "DATA:,%41%4",
                ])?
                .to_owned(),
            _ => self.u.arbitrary::<String>()?,
        }))
    }
}

/// `data:application/octet-stream,` with every byte percent-encoded (RFC 2397).
fn data_uri(bin: &[u8]) -> String {
    let mut s = String::from("data:application/octet-stream,");
    for b in bin {
        s.push_str(&format!("%{b:02X}"));
    }
    s
}

/// A GLB (glTF 2.0 §4.4) of `json` and, when not empty, a BIN chunk of `bin`.
pub fn glb_file(json: &[u8], bin: &[u8]) -> Vec<u8> {
    let pad = |n: usize| (4 - n % 4) % 4;
    let json_len = json.len() + pad(json.len());
    let bin_len = bin.len() + pad(bin.len());
    let total = 12 + 8 + json_len + if bin.is_empty() { 0 } else { 8 + bin_len };
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(json_len as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(json);
    out.resize(out.len() + pad(json.len()), b' ');
    if !bin.is_empty() {
        out.extend_from_slice(&(bin_len as u32).to_le_bytes());
        out.extend_from_slice(b"BIN\0");
        out.extend_from_slice(bin);
        out.resize(out.len() + pad(bin.len()), 0);
    }
    out
}
