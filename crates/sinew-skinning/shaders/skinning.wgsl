// sinew GPU skinning: morph targets, then linear blend skinning, for every instance of one
// primitive in one dispatch. The only shader of both GPU back ends: wgpu compiles it as WGSL,
// the Vulkan back end translates it to SPIR-V with naga. Buffer layouts are documented in
// `src/gpu/mod.rs` (`PackedMesh`, `OutputLayout`); keep the two in sync.
//
// Where the output goes is the engine's choice (`OutputLayout`): each stream of instance i,
// vertex v starts at word out_base + i * out_instance_stride + offset + v * stride and holds
// `components` (3 or 4) floats; 0 components = that stream is not written. How the layout
// reaches the shader: each stream's `stride` and `components` are pipeline-overridable
// constants (`override` below; WGSL "Override Declarations"), one compute
// pipeline per distinct set of values, created once by each back end and cached; `out_base`,
// `out_instance_stride` and the stream offsets vary per batch (and per mesh), so they are
// uniforms. With constant widths and strides each store is three or four unconditional
// word writes at a constant stride, not a branch on a uniform.
//
// Semantics (glTF 2.0 §3.7.2.2 "Morph Targets", §3.7.3 "Skins"):
//   morphed = base + Σ_k w_k · Δ_k                    (POSITION, NORMAL, TANGENT.xyz)
//   M       = Σ_i w_i · jointMatrix[joint_i]          (all influence sets, weights renormalized
//                                                      on the CPU at upload)
//   p' = M · (p, 1);  n' = normalize(M3 · n);  t' = (normalize(M3 · t.xyz), t.w)
// where M3 is the upper 3×3 of M; only M's first three rows are uploaded and blended (the
// fourth never reaches the output). A primitive without influence sets is only morphed
// (normals and tangents still renormalized).

struct Params {
    vertex_count: u32,
    instance_count: u32,
    joint_count: u32,
    target_count: u32,
    // Number of JOINTS_n/WEIGHTS_n sets; 0 = morph only.
    set_count: u32,
    // vec4s per vertex in `base`, `morph_deltas` and `skinned`: 1 + has normals + has tangents.
    attr_stride: u32,
    // bit 0: normals present, bit 1: tangents present.
    flags: u32,
    // Where this batch's output starts, in 4-byte words (strides and widths: the overrides).
    out_base: u32,
    out_instance_stride: u32,
    position_offset: u32,
    normal_offset: u32,
    tangent_offset: u32,
}

// The output layout's shape, in 4-byte words (`ShaderLayout` in `src/gpu/layout.rs`). The
// defaults are `OutputFormat::default()` for a primitive with every stream: interleaved
// `vec4`s, 12 words a vertex.
override position_stride: u32 = 12u;
override position_components: u32 = 4u;
override normal_stride: u32 = 12u;
override normal_components: u32 = 4u;
override tangent_stride: u32 = 12u;
override tangent_components: u32 = 4u;

@group(0) @binding(0) var<uniform> params: Params;
// Per vertex: position (xyz, 1), [normal (xyz, 0)], [tangent (xyz, w)].
@group(0) @binding(1) var<storage, read> base: array<vec4<f32>>;
// Per vertex, per set: 2 words of u16 joint indices (j0 | j1 << 16, j2 | j3 << 16), then the
// 4 renormalized weights as f32 bits.
@group(0) @binding(2) var<storage, read> influences: array<u32>;
// Target-major: target k, vertex v, attribute a at (k * vertex_count + v) * attr_stride + a.
@group(0) @binding(3) var<storage, read> morph_deltas: array<vec4<f32>>;
// Instance i, joint j at i * joint_count + j: the first three rows of the joint matrix, as
// the three columns of a mat3x4 (48 bytes). The fourth row never reaches the output: a
// position's xyz is rows 0-2 times (p, 1), and w is written as 1.
@group(0) @binding(4) var<storage, read> joint_matrices: array<mat3x4<f32>>;
// Instance i, target k at i * target_count + k.
@group(0) @binding(5) var<storage, read> morph_weights: array<f32>;
// Laid out as the `out_*` and `*_offset` parameters and the `*_stride` and `*_components`
// overrides say.
@group(0) @binding(6) var<storage, read_write> skinned: array<f32>;

// Writes the first `components` (3 or 4) floats of `value` from word `at`; `components` is
// an override, so the branch is resolved when the pipeline is created.
fn store(at: u32, components: u32, value: vec4<f32>) {
    skinned[at] = value.x;
    skinned[at + 1u] = value.y;
    skinned[at + 2u] = value.z;
    if components == 4u {
        skinned[at + 3u] = value.w;
    }
}

// Normalizes, leaving a zero vector zero (never NaN).
fn safe_normalize(v: vec3<f32>) -> vec3<f32> {
    let len2 = dot(v, v);
    if len2 > 0.0 {
        return v * inverseSqrt(len2);
    }
    return v;
}

fn add_influence(m: ptr<function, mat3x4<f32>>, joint_base: u32, joint: u32, w: f32) {
    if w != 0.0 {
        let j = joint_matrices[joint_base + joint];
        *m = *m + j * w;
    }
}

@compute @workgroup_size(64)
fn main(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    // The grid is 2-D only because one dimension is limited to 65,535 workgroups.
    let index = (wid.y * nwg.x + wid.x) * 64u + lid;
    if index >= params.vertex_count * params.instance_count {
        return;
    }
    let instance = index / params.vertex_count;
    let v = index - instance * params.vertex_count;
    let stride = params.attr_stride;
    let has_normals = (params.flags & 1u) != 0u;
    let has_tangents = (params.flags & 2u) != 0u;

    let b = v * stride;
    var p = base[b].xyz;
    var n = vec3<f32>(0.0);
    var t = vec4<f32>(0.0);
    if has_normals {
        n = base[b + 1u].xyz;
    }
    if has_tangents {
        t = base[b + stride - 1u];
    }

    // Morph targets first (§3.7.2.2); a zero weight costs no memory traffic.
    let weight_base = instance * params.target_count;
    for (var k = 0u; k < params.target_count; k++) {
        let w = morph_weights[weight_base + k];
        if w != 0.0 {
            let d = (k * params.vertex_count + v) * stride;
            p += w * morph_deltas[d].xyz;
            if has_normals {
                n += w * morph_deltas[d + 1u].xyz;
            }
            if has_tangents {
                t = vec4<f32>(t.xyz + w * morph_deltas[d + stride - 1u].xyz, t.w);
            }
        }
    }

    if params.set_count > 0u {
        // The blended matrix's first three rows, as columns (see `joint_matrices`).
        var m = mat3x4<f32>(vec4<f32>(0.0), vec4<f32>(0.0), vec4<f32>(0.0));
        let joint_base = instance * params.joint_count;
        let inf_base = v * params.set_count * 6u;
        for (var s = 0u; s < params.set_count; s++) {
            let o = inf_base + s * 6u;
            let j01 = influences[o];
            let j23 = influences[o + 1u];
            add_influence(&m, joint_base, j01 & 0xffffu, bitcast<f32>(influences[o + 2u]));
            add_influence(&m, joint_base, j01 >> 16u, bitcast<f32>(influences[o + 3u]));
            add_influence(&m, joint_base, j23 & 0xffffu, bitcast<f32>(influences[o + 4u]));
            add_influence(&m, joint_base, j23 >> 16u, bitcast<f32>(influences[o + 5u]));
        }
        // Row vector times mat3x4: component r is dot(v, column r) = row r of M times v.
        p = vec4<f32>(p, 1.0) * m;
        n = vec4<f32>(n, 0.0) * m;
        t = vec4<f32>(vec4<f32>(t.xyz, 0.0) * m, t.w);
    }

    let o = params.out_base + instance * params.out_instance_stride;
    store(o + params.position_offset + v * position_stride, position_components,
          vec4<f32>(p, 1.0));
    if has_normals && normal_components != 0u {
        store(o + params.normal_offset + v * normal_stride, normal_components,
              vec4<f32>(safe_normalize(n), 0.0));
    }
    if has_tangents && tangent_components != 0u {
        store(o + params.tangent_offset + v * tangent_stride, tangent_components,
              vec4<f32>(safe_normalize(t.xyz), t.w));
    }
}
