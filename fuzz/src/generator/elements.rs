//! The elements of a generated document (see [`Generator`]).

use serde_json::{json, Map, Value};

use super::*;

impl<'a, 'b> Generator<'a, 'b> {
    pub(super) fn document(&mut self, bin: &[u8], glb: bool) -> G<Value> {
        let mut doc = Map::new();
        let version = if self.rare()? {
            self.pick(&["2.1", "1.0", "2", "", "3.0"])?
        } else {
            "2.0"
        };
        doc.insert("asset".into(), json!({ "version": version }));
        let mut buffers = Vec::new();
        for b in 0..self.buffers {
            let mut o = Map::new();
            let len = if self.rare()? {
                self.bytes()?
            } else {
                json!(bin.len())
            };
            o.insert("byteLength".into(), len);
            if !(glb && b == 0) || self.rare()? {
                o.insert("uri".into(), self.uri(bin)?);
            }
            buffers.push(Value::Object(o));
        }
        doc.insert("buffers".into(), Value::Array(buffers));
        let views = (0..self.views)
            .map(|_| {
                let mut o = Map::new();
                o.insert("buffer".into(), self.index(self.buffers)?);
                // Mostly a view from a multiple of 16 to the end of the buffer.
                let offset = 16 * self.u.int_in_range(0..=bin.len() / 32)?;
                if self.rare()? {
                    o.insert("byteOffset".into(), self.bytes()?);
                    o.insert("byteLength".into(), self.bytes()?);
                } else {
                    o.insert("byteOffset".into(), json!(offset));
                    o.insert("byteLength".into(), json!(bin.len() - offset));
                }
                if self.u.ratio(1, 6)? {
                    let stride = if self.rare()? {
                        json!(self.pick(&[0u64, 1, 3, 256, 1 << 32])?)
                    } else {
                        json!(4 * self.u.int_in_range(16..=40u64)?)
                    };
                    o.insert("byteStride".into(), stride);
                }
                Ok(Value::Object(o))
            })
            .collect::<G<Vec<_>>>()?;
        doc.insert("bufferViews".into(), Value::Array(views));
        let accessors = (0..self.accessors)
            .map(|_| self.accessor())
            .collect::<G<Vec<_>>>()?;
        doc.insert("accessors".into(), Value::Array(accessors));
        let meshes = (0..self.meshes)
            .map(|_| self.mesh())
            .collect::<G<Vec<_>>>()?;
        doc.insert("meshes".into(), Value::Array(meshes));
        let nodes = self.hierarchy()?;
        doc.insert("nodes".into(), Value::Array(nodes));
        if self.nodes == 0 && !self.rare()? {
            self.skins = 0;
        }
        let skins = (0..self.skins)
            .map(|_| self.skin())
            .collect::<G<Vec<_>>>()?;
        doc.insert("skins".into(), Value::Array(skins));
        let animations = (0..self.u.int_in_range(0..=2)?)
            .map(|_| self.animation())
            .collect::<G<Vec<_>>>()?;
        doc.insert("animations".into(), Value::Array(animations));
        self.materials_and_images(&mut doc, bin)?;
        let scenes = self.u.int_in_range(0..=2)?;
        let scene_list = (0..scenes)
            .map(|_| {
                // Mostly roots that are roots: node 0 and a few more.
                let roots = if self.rare()? {
                    (0..self.u.int_in_range(0..=3)?)
                        .map(|_| self.index(self.nodes))
                        .collect::<G<Vec<_>>>()?
                } else if self.nodes > 0 {
                    vec![json!(0)]
                } else {
                    Vec::new()
                };
                Ok(json!({ "nodes": roots }))
            })
            .collect::<G<Vec<_>>>()?;
        doc.insert("scenes".into(), Value::Array(scene_list));
        if scenes > 0 && self.u.ratio(1, 2)? || self.rare()? {
            doc.insert("scene".into(), self.index(scenes)?);
        }
        if self.rare()? {
            let e = self.pick(&[
                "KHR_mesh_quantization",
                "KHR_texture_transform",
                "EXT_unknown",
            ])?;
            doc.insert("extensionsUsed".into(), json!([e]));
            if self.u.ratio(1, 2)? {
                doc.insert("extensionsRequired".into(), json!([e]));
            }
        }
        if self.lights > 0 {
            let kind = if self.rare()? {
                "area"
            } else {
                self.pick(&["point", "spot", "directional"])?
            };
            doc.insert(
                "extensions".into(),
                json!({"KHR_lights_punctual": {"lights": [{"type": kind, "range": self.float()?}]}}),
            );
        }
        Ok(Value::Object(doc))
    }

    pub(super) fn accessor(&mut self) -> G<Value> {
        let mut o = Map::new();
        if !self.rare()? {
            o.insert("bufferView".into(), self.index(self.views)?);
        }
        if self.u.ratio(1, 8)? || self.rare()? {
            o.insert("byteOffset".into(), self.bytes()?);
        }
        // The first accessors are one of each kind that some use needs.
        const KINDS: [(&str, u64); 7] = [
            ("SCALAR", 5126),
            ("VEC3", 5126),
            ("VEC4", 5126),
            ("VEC4", 5121),
            ("SCALAR", 5123),
            ("MAT4", 5126),
            ("VEC2", 5126),
        ];
        let (ty, ct) = if self.kinds.len() < KINDS.len() && !self.rare()? {
            KINDS[self.kinds.len()]
        } else if self.rare()? {
            (
                self.pick(&["VEC5", "MAT2", "MAT3", "SCALAR"])?,
                self.pick(&[5124u64, 0, 70_000, 5122])?,
            )
        } else {
            self.pick(&[
                ("SCALAR", 5126),
                ("SCALAR", 5126),
                ("VEC3", 5126),
                ("VEC3", 5126),
                ("VEC4", 5126),
                ("VEC4", 5126),
                ("VEC4", 5121),
                ("VEC4", 5123),
                ("SCALAR", 5123),
                ("SCALAR", 5125),
                ("MAT4", 5126),
                ("VEC2", 5126),
                ("VEC3", 5122),
                ("VEC4", 5120),
            ])?
        };
        self.kinds.push((ty, ct));
        o.insert("componentType".into(), json!(ct));
        let count = if self.rare()? {
            self.count()?
        } else if ty == "MAT4" {
            json!(self.u.int_in_range(1..=self.common_count)?)
        } else {
            json!(self.common_count)
        };
        o.insert("count".into(), count);
        o.insert("type".into(), json!(ty));
        let first_kinds = self.kinds.len() <= KINDS.len();
        if !first_kinds && (5120..=5123).contains(&ct) && self.u.ratio(1, 4)? || self.rare()? {
            o.insert("normalized".into(), json!(self.u.arbitrary::<bool>()?));
        }
        if self.u.ratio(1, 48)? {
            let mut indices = Map::new();
            indices.insert("bufferView".into(), self.index(self.views)?);
            if self.u.ratio(1, 3)? {
                indices.insert("byteOffset".into(), self.bytes()?);
            }
            indices.insert(
                "componentType".into(),
                json!(if self.rare()? {
                    5126
                } else {
                    self.pick(&[5121u64, 5123, 5125])?
                }),
            );
            let mut values = Map::new();
            values.insert("bufferView".into(), self.index(self.views)?);
            if self.u.ratio(1, 3)? {
                values.insert("byteOffset".into(), self.bytes()?);
            }
            let count = if self.rare()? {
                self.count()?
            } else {
                json!(1)
            };
            o.insert(
                "sparse".into(),
                json!({"count": count, "indices": indices, "values": values}),
            );
        }
        Ok(Value::Object(o))
    }

    pub(super) fn mesh(&mut self) -> G<Value> {
        let targets = self.u.int_in_range(0..=2)?;
        let primitives = (0..self.u.int_in_range(1..=2)?)
            .map(|_| {
                let mut attributes = Map::new();
                if !self.rare()? {
                    let index = self.accessor_index(VEC3_FLOAT)?;
                    attributes.insert("POSITION".into(), index);
                }
                for _ in 0..self.u.int_in_range(0..=4)? {
                    let name = self.pick(&[
                        "POSITION",
                        "POSITION",
                        "NORMAL",
                        "TANGENT",
                        "TEXCOORD_0",
                        "TEXCOORD_1",
                        "COLOR_0",
                        "JOINTS_0",
                        "WEIGHTS_0",
                        "JOINTS_1",
                        "WEIGHTS_1",
                        "_CUSTOM",
                        "TEXCOORD_99999999999999999999",
                    ])?;
                    let want = match name {
                        "POSITION" | "NORMAL" => VEC3_FLOAT,
                        "TANGENT" | "COLOR_0" | "WEIGHTS_0" | "WEIGHTS_1" => VEC4_FLOAT,
                        "JOINTS_0" | "JOINTS_1" => JOINTS,
                        "TEXCOORD_0" | "TEXCOORD_1" => TEXCOORDS,
                        _ => TIMES,
                    };
                    let index = self.accessor_index(want)?;
                    attributes.insert(name.into(), index);
                }
                let mut p = Map::new();
                p.insert("attributes".into(), Value::Object(attributes));
                if self.u.ratio(1, 3)? {
                    let index = self.accessor_index(INDICES)?;
                    p.insert("indices".into(), index);
                }
                self.opt_index(&mut p, "material", self.materials)?;
                if self.u.ratio(1, 5)? {
                    let mode = if self.rare()? {
                        8
                    } else {
                        self.u.int_in_range(0..=6u64)?
                    };
                    p.insert("mode".into(), json!(mode));
                }
                let targets = (0..targets)
                    .map(|_| {
                        let mut t = Map::new();
                        for name in ["POSITION", "NORMAL", "TANGENT"] {
                            if self.u.ratio(1, 2)? {
                                let index = self.accessor_index(VEC3_FLOAT)?;
                                t.insert(name.into(), index);
                            }
                        }
                        Ok(Value::Object(t))
                    })
                    .collect::<G<Vec<_>>>()?;
                if !targets.is_empty() {
                    p.insert("targets".into(), Value::Array(targets));
                }
                Ok(Value::Object(p))
            })
            .collect::<G<Vec<_>>>()?;
        let mut m = Map::new();
        m.insert("primitives".into(), Value::Array(primitives));
        if self.u.ratio(1, 3)? {
            m.insert("weights".into(), self.floats(targets)?);
        }
        Ok(Value::Object(m))
    }

    /// The nodes: a chain, a star, a binary tree, random links, or links with self-children,
    /// cycles and second parents; each node with hostile transforms now and then.
    pub(super) fn hierarchy(&mut self) -> G<Vec<Value>> {
        let n = self.nodes;
        let shape = self.u.int_in_range(0..=4)?;
        let mut nodes = Vec::with_capacity(n);
        for i in 0..n {
            let children: Vec<Value> = match shape {
                0 => (i + 1 < n).then(|| json!(i + 1)).into_iter().collect(),
                1 if i == 0 => (1..n).map(|c| json!(c)).collect(),
                1 => Vec::new(),
                2 => [2 * i + 1, 2 * i + 2]
                    .into_iter()
                    .filter(|&c| c < n)
                    .map(|c| json!(c))
                    .collect(),
                3 => {
                    // Children only after the parent: a forest, unless the index is hostile.
                    let mut c = Vec::new();
                    if i + 1 < n && self.u.ratio(1, 2)? {
                        c.push(json!(self.u.int_in_range(i + 1..=n - 1)?));
                    }
                    c
                }
                _ => (0..self.u.int_in_range(0..=2)?)
                    .map(|_| self.index(n))
                    .collect::<G<Vec<_>>>()?,
            };
            // Big documents get plain nodes only, so that generating stays fast.
            let mut o = Map::new();
            if !children.is_empty() {
                o.insert("children".into(), Value::Array(children));
            }
            if n <= 64 || i < 8 {
                self.opt_index(&mut o, "mesh", self.meshes)?;
                self.opt_index(&mut o, "skin", self.skins)?;
                self.opt_index(&mut o, "camera", self.cameras)?;
                if self.lights > 0 && self.u.ratio(1, 4)? || self.rare()? {
                    o.insert(
                        "extensions".into(),
                        json!({"KHR_lights_punctual": {"light": self.index(self.lights)?}}),
                    );
                }
                match self.u.int_in_range(0..=5)? {
                    0 => {
                        o.insert("matrix".into(), self.floats(16)?);
                    }
                    1 => {
                        o.insert("translation".into(), self.floats(3)?);
                        o.insert("rotation".into(), self.floats(4)?);
                        o.insert("scale".into(), self.floats(3)?);
                    }
                    2 => {
                        let n = self.u.int_in_range(0..=3)?;
                        o.insert("weights".into(), self.floats(n)?);
                    }
                    _ => {}
                }
                if self.u.ratio(1, 10)? {
                    o.insert("name".into(), json!(self.u.arbitrary::<String>()?));
                }
            }
            nodes.push(Value::Object(o));
        }
        Ok(nodes)
    }

    pub(super) fn skin(&mut self) -> G<Value> {
        let joints = if self.u.ratio(1, 8)? {
            self.u.int_in_range(0..=400)?
        } else {
            self.u.int_in_range(1..=6)?
        };
        let joints = (0..joints)
            .map(|_| self.index(self.nodes))
            .collect::<G<Vec<_>>>()?;
        let mut o = Map::new();
        o.insert("joints".into(), Value::Array(joints));
        if self.u.ratio(1, 2)? {
            let index = self.accessor_index(MATRICES)?;
            o.insert("inverseBindMatrices".into(), index);
        }
        if self.u.ratio(1, 4)? {
            o.insert("skeleton".into(), self.index(self.nodes)?);
        }
        Ok(Value::Object(o))
    }

    pub(super) fn animation(&mut self) -> G<Value> {
        let samplers = self.u.int_in_range(0..=3)?;
        let sampler_list = (0..samplers)
            .map(|_| {
                let mut o = Map::new();
                let input = self.accessor_index(TIMES)?;
                o.insert("input".into(), input);
                let want = *self.u.choose(&[VEC3_FLOAT, VEC4_FLOAT, WEIGHTS])?;
                let output = self.accessor_index(want)?;
                o.insert("output".into(), output);
                if self.u.ratio(2, 3)? {
                    o.insert(
                        "interpolation".into(),
                        json!(if self.rare()? {
                            "CUBIC"
                        } else {
                            self.pick(&["LINEAR", "STEP", "CUBICSPLINE"])?
                        }),
                    );
                }
                Ok(Value::Object(o))
            })
            .collect::<G<Vec<_>>>()?;
        let channels = if samplers > 0 || self.rare()? {
            self.u.int_in_range(0..=4)?
        } else {
            0
        };
        let channels = (0..channels)
            .map(|_| {
                let mut target = Map::new();
                if self.u.ratio(7, 8)? {
                    target.insert("node".into(), self.index(self.nodes)?);
                }
                target.insert(
                    "path".into(),
                    json!(if self.rare()? {
                        self.pick(&["pointer", "matrix"])?
                    } else {
                        self.pick(&["translation", "rotation", "scale", "weights"])?
                    }),
                );
                Ok(json!({"sampler": self.index(samplers)?, "target": target}))
            })
            .collect::<G<Vec<_>>>()?;
        Ok(json!({"samplers": sampler_list, "channels": channels}))
    }

    pub(super) fn materials_and_images(
        &mut self,
        doc: &mut Map<String, Value>,
        bin: &[u8],
    ) -> G<()> {
        let images = (0..self.images)
            .map(|_| {
                let mut o = Map::new();
                if self.u.ratio(1, 2)? {
                    o.insert("uri".into(), self.uri(bin)?);
                } else {
                    o.insert("bufferView".into(), self.index(self.views)?);
                }
                if self.u.ratio(1, 2)? {
                    o.insert(
                        "mimeType".into(),
                        json!(self.pick(&["image/png", "image/jpeg", "image/webp", ""])?),
                    );
                }
                Ok(Value::Object(o))
            })
            .collect::<G<Vec<_>>>()?;
        doc.insert("images".into(), Value::Array(images));
        let samplers = (0..self.samplers)
            .map(|_| Ok(json!({"magFilter": self.count()?, "wrapS": self.count()?})))
            .collect::<G<Vec<_>>>()?;
        doc.insert("samplers".into(), Value::Array(samplers));
        let textures = (0..self.textures)
            .map(|_| {
                let mut o = Map::new();
                self.opt_index(&mut o, "source", self.images)?;
                self.opt_index(&mut o, "sampler", self.samplers)?;
                Ok(Value::Object(o))
            })
            .collect::<G<Vec<_>>>()?;
        doc.insert("textures".into(), Value::Array(textures));
        let materials = (0..self.materials)
            .map(|_| {
                let mut pbr = Map::new();
                pbr.insert("baseColorFactor".into(), self.floats(4)?);
                pbr.insert("metallicFactor".into(), self.float()?);
                if self.textures > 0 || self.rare()? {
                    let texture = json!({
                        "index": self.index(self.textures)?,
                        "texCoord": if self.rare()? { self.count()? } else { json!(0) },
                        "extensions": {"KHR_texture_transform": {
                            "offset": self.floats(2)?, "rotation": self.float()?, "scale": self.floats(2)?
                        }}
                    });
                    pbr.insert("baseColorTexture".into(), texture);
                }
                let alpha_mode = if self.rare()? {
                    "CLEAR"
                } else {
                    self.pick(&["OPAQUE", "MASK", "BLEND"])?
                };
                Ok(json!({
                    "pbrMetallicRoughness": pbr,
                    "alphaMode": alpha_mode,
                    "alphaCutoff": self.float()?
                }))
            })
            .collect::<G<Vec<_>>>()?;
        doc.insert("materials".into(), Value::Array(materials));
        let cameras = (0..self.cameras)
            .map(|_| {
                let (yfov, znear, zfar) = if self.rare()? {
                    (self.float()?, self.float()?, self.float()?)
                } else {
                    (json!(0.8), json!(0.1), json!(100.0))
                };
                Ok(json!({"type": "perspective", "perspective": {
                    "yfov": yfov, "znear": znear, "zfar": zfar
                }}))
            })
            .collect::<G<Vec<_>>>()?;
        doc.insert("cameras".into(), Value::Array(cameras));
        Ok(())
    }
}
