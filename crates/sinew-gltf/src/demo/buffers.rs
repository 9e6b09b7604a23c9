//! The BIN chunk and the bufferViews and accessors that describe it.

use glam::{Mat4, Quat, Vec3};
use serde_json::{json, Value};

use super::{ALIGNMENT, ARRAY_BUFFER, FLOAT, UNSIGNED_BYTE, UNSIGNED_SHORT};

/// The BIN chunk under construction, with the bufferViews and accessors that point into it.
#[derive(Default)]
pub(super) struct Buffers {
    pub(super) bin: Vec<u8>,
    pub(super) views: Vec<Value>,
    pub(super) accessors: Vec<Value>,
}

/// An exact JSON number for an `f32`: its shortest round-trip decimal, so a reader parsing the
/// JSON as `f32` gets the very same value back (matters for accessor min/max).
pub(super) fn num(x: f32) -> Value {
    let shortest: f64 = format!("{x}").parse().unwrap_or(0.0);
    json!(shortest)
}

pub(super) fn nums(xs: &[f32]) -> Value {
    Value::Array(xs.iter().map(|&x| num(x)).collect())
}

impl Buffers {
    /// Appends a new bufferView, 4-byte aligned (§3.6.2.4 "Data Alignment"), whose bytes
    /// `write` appends to the buffer.
    pub(super) fn view(&mut self, target: Option<u32>, write: impl FnOnce(&mut Vec<u8>)) -> usize {
        self.bin
            .resize(self.bin.len().next_multiple_of(ALIGNMENT), 0);
        let offset = self.bin.len();
        write(&mut self.bin);
        let mut view =
            json!({"buffer": 0, "byteOffset": offset, "byteLength": self.bin.len() - offset});
        if let Some(target) = target {
            view["target"] = json!(target);
        }
        self.views.push(view);
        self.views.len() - 1
    }

    pub(super) fn accessor(
        &mut self,
        view: usize,
        component: u32,
        count: usize,
        kind: &str,
    ) -> usize {
        self.accessors.push(json!({
            "bufferView": view, "componentType": component, "count": count, "type": kind,
        }));
        self.accessors.len() - 1
    }

    /// A FLOAT accessor of `N`-component elements; `bounds` adds per-component min/max
    /// (required for POSITION and animation inputs, §3.6.2.5 "Accessors Bounds").
    pub(super) fn floats<const N: usize>(
        &mut self,
        data: &[[f32; N]],
        kind: &str,
        target: Option<u32>,
        bounds: bool,
    ) -> usize {
        let view = self.view(target, |bin| {
            bin.reserve(data.len() * N * 4);
            for x in data.iter().flatten() {
                bin.extend_from_slice(&x.to_le_bytes());
            }
        });
        let index = self.accessor(view, FLOAT, data.len(), kind);
        if bounds {
            let mut min = [f32::INFINITY; N];
            let mut max = [f32::NEG_INFINITY; N];
            for element in data {
                for c in 0..N {
                    min[c] = min[c].min(element[c]);
                    max[c] = max[c].max(element[c]);
                }
            }
            self.accessors[index]["min"] = nums(&min);
            self.accessors[index]["max"] = nums(&max);
        }
        index
    }

    pub(super) fn vec3s(&mut self, data: &[Vec3], target: Option<u32>, bounds: bool) -> usize {
        let arrays: Vec<[f32; 3]> = data.iter().map(|v| v.to_array()).collect();
        self.floats(&arrays, "VEC3", target, bounds)
    }

    pub(super) fn scalars(&mut self, data: &[f32], bounds: bool) -> usize {
        let arrays: Vec<[f32; 1]> = data.iter().map(|&x| [x]).collect();
        self.floats(&arrays, "SCALAR", None, bounds)
    }

    pub(super) fn quats(&mut self, data: &[Quat]) -> usize {
        let arrays: Vec<[f32; 4]> = data.iter().map(|q| q.to_array()).collect();
        self.floats(&arrays, "VEC4", None, false)
    }

    pub(super) fn u16s(&mut self, data: &[u16], target: Option<u32>) -> usize {
        let view = self.view(target, |bin| {
            for x in data {
                bin.extend_from_slice(&x.to_le_bytes());
            }
        });
        self.accessor(view, UNSIGNED_SHORT, data.len(), "SCALAR")
    }

    pub(super) fn joints(&mut self, data: &[[u8; 4]]) -> usize {
        let view = self.view(Some(ARRAY_BUFFER), |bin| bin.extend(data.iter().flatten()));
        self.accessor(view, UNSIGNED_BYTE, data.len(), "VEC4")
    }

    pub(super) fn matrices(&mut self, data: &[Mat4]) -> usize {
        let arrays: Vec<[f32; 16]> = data.iter().map(|m| m.to_cols_array()).collect();
        self.floats(&arrays, "MAT4", None, false)
    }
}

// ---------------------------------------------------------------------------------------------
// Animations (§3.11 "Animations"; interpolation per Appendix C).
