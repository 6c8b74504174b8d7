// Batched PHMM forward pass: ln P(window | model, theta) for many ragged windows at once.
// GPU twin of src/backend/cpu/phmm_forward.rs; the host side is src/backend/gpu/phmm_forward.rs.
//
// One workgroup per window, 64 invocations; invocation i owns states i, i + 64, ... Alpha is
// double-buffered in workgroup memory with one barrier per time step. Log space, f32.
//
// Precision: the host subtracts one reference point r (f64) from every sample and every theta
// and folds it into the offsets (b'_j = W_j r + b_j - r), so x' - mu'_j = x - mu_j is formed
// from small numbers. Every RENORM steps alpha is shifted by its maximum c and c is added to a
// compensated (Kahan) sum, so alpha itself stays small and f32 rounding does not grow with
// the window length. -inf is represented by NEG (finite, so no inf/NaN arithmetic).
//
// Buffer layout:
//   @binding(0) xyz:     array<vec4<f32>>, T samples, (x - r, y - r, z - r, 0).
//   @binding(1) states:  array<State>, every model's states back to back (from models[m].state_off):
//                        w0, w1, w2 = rows of W_j with b'_j in .w; l0 = (L^-1[0], [1], [2], [3]),
//                        l1 = (L^-1[4], [5], ln_norm_j, ln_init_j) (L^-1 row-major lower triangle).
//   @binding(2) trans:   array<f32>, model m's ln a_{i,i+d} at trans_off + i * (band + 1) + d (NEG
//                        outside the matrix).
//   @binding(3) models:  array<Model> (states, band, state_off, trans_off).
//   @binding(4) windows: array<Win> (start, len, model, first_end, theta - r); the result sums
//                        over end states first_end .. states (0: all end states, the paper's).
//   @binding(5) out_buf: array<vec4<f32>>, per window (s, comp, lse, 0): the log-likelihood is
//                        (s + comp) + lse, summed by the host in f64; lse <= NEG / 2 means -inf.
//
// Invariants: after the barrier of step t, alpha[cur][j] + (s + comp) = ln alpha_t(j) for every
// state j (NEG when unreachable); every invocation computes the same c and sum; loops around
// barriers depend only on the window (uniform per workgroup).

const WG: u32 = 64u;
const MAX_STATES: u32 = 512u;
const RENORM: u32 = 16u;
const NEG: f32 = -1.0e30;
const HALF_NEG: f32 = -5.0e29;

struct State {
    w0: vec4<f32>,
    w1: vec4<f32>,
    w2: vec4<f32>,
    l0: vec4<f32>,
    l1: vec4<f32>,
}

struct Model {
    states: u32,
    band: u32,
    state_off: u32,
    trans_off: u32,
}

struct Win {
    start: u32,
    len: u32,
    model: u32,
    first_end: u32,
    theta: vec4<f32>,
}

@group(0) @binding(0) var<storage, read> xyz: array<vec4<f32>>;
@group(0) @binding(1) var<storage, read> states: array<State>;
@group(0) @binding(2) var<storage, read> trans: array<f32>;
@group(0) @binding(3) var<storage, read> models: array<Model>;
@group(0) @binding(4) var<storage, read> windows: array<Win>;
@group(0) @binding(5) var<storage, read_write> out_buf: array<vec4<f32>>;

var<workgroup> alpha: array<f32, 1024>; // 2 * MAX_STATES
var<workgroup> mu: array<vec4<f32>, MAX_STATES>;
var<workgroup> win_u: Win;
var<workgroup> model_u: Model;

fn emission(st: State, m: vec4<f32>, x: vec4<f32>) -> f32 {
    let d = x.xyz - m.xyz;
    let z0 = st.l0.x * d.x;
    let z1 = st.l0.y * d.x + st.l0.z * d.y;
    let z2 = st.l0.w * d.x + st.l1.x * d.y + st.l1.y * d.z;
    return st.l1.z - 0.5 * (z0 * z0 + z1 * z1 + z2 * z2);
}

// Max of alpha[buf * MAX_STATES + 0 .. s), read identically by every invocation.
fn alpha_max(buf: u32, s: u32) -> f32 {
    var c = NEG;
    for (var j = 0u; j < s; j++) {
        c = max(c, alpha[buf * MAX_STATES + j]);
    }
    return c;
}

@compute @workgroup_size(64)
fn main(
    @builtin(workgroup_id) wg: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let wi = wg.y * nwg.x + wg.x;
    if (wi >= arrayLength(&windows)) {
        return;
    }
    if (lid == 0u) {
        win_u = windows[wi];
        model_u = models[windows[wi].model];
    }
    let w = workgroupUniformLoad(&win_u);
    let md = workgroupUniformLoad(&model_u);
    let s = md.states;
    let bw = md.band;

    let x0 = xyz[w.start];
    for (var j = lid; j < s; j += WG) {
        let st = states[md.state_off + j];
        let th = w.theta.xyz;
        let m = vec4<f32>(
            dot(st.w0.xyz, th) + st.w0.w,
            dot(st.w1.xyz, th) + st.w1.w,
            dot(st.w2.xyz, th) + st.w2.w,
            0.0,
        );
        mu[j] = m;
        alpha[j] = max(st.l1.w + emission(st, m, x0), NEG);
    }
    workgroupBarrier();

    var sum = 0.0;
    var comp = 0.0;
    var cur = 0u;
    for (var t = 1u; t < w.len; t++) {
        var c = 0.0;
        if (t % RENORM == 0u) {
            c = alpha_max(cur, s);
            if (c <= HALF_NEG) {
                c = 0.0;
            }
            // Kahan: sum + comp accumulates every shift exactly enough for f32.
            let y = c - comp;
            let nsum = sum + y;
            comp = (nsum - sum) - y;
            sum = nsum;
        }
        let x = xyz[w.start + t];
        let prev = cur * MAX_STATES;
        let next = (1u - cur) * MAX_STATES;
        for (var j = lid; j < s; j += WG) {
            var m = NEG;
            var acc = 0.0;
            for (var d = 0u; d <= min(bw, j); d++) {
                let v = max(alpha[prev + j - d] + trans[md.trans_off + (j - d) * (bw + 1u) + d], NEG);
                if (v > m) {
                    acc = acc * exp(m - v) + 1.0;
                    m = v;
                } else {
                    acc += exp(v - m);
                }
            }
            var a = NEG;
            if (m > HALF_NEG) {
                a = max(m + log(acc) - c + emission(states[md.state_off + j], mu[j], x), NEG);
            }
            alpha[next + j] = a;
        }
        cur = 1u - cur;
        workgroupBarrier();
    }

    if (lid == 0u) {
        let base = cur * MAX_STATES;
        var m = NEG;
        for (var j = w.first_end; j < s; j++) {
            m = max(m, alpha[base + j]);
        }
        var lse = NEG;
        if (m > HALF_NEG) {
            var acc = 0.0;
            for (var j = w.first_end; j < s; j++) {
                acc += exp(alpha[base + j] - m);
            }
            lse = m + log(acc);
        }
        // comp holds the negated rounding error of sum.
        out_buf[wi] = vec4<f32>(sum, -comp, lse, 0.0);
    }
}
