// Batched PHMM forward pass: ln P(window | model, theta) for many ragged windows at once.
// GPU twin of src/backend/cpu/phmm_forward.rs; the host side is src/backend/gpu/phmm_forward.rs.
//
// Layout (occupancy): one invocation per state, `lanes` (= the state count of every model in the
// dispatch) consecutive invocations per window, and `per_group` = WG / lanes windows per
// workgroup. The host picks WG (an override: 64, 128, 256 or 512) per state count so few lanes
// idle (50 states: WG 256, 5 windows, 250 of 256 lanes busy) and sorts windows by length, so
// the windows sharing a workgroup end at nearly the same step. Everything a state needs per
// sample lives in the invocation's registers, loaded once per window; per sample an invocation
// loads one sample, reads its own and its neighbours' alpha from workgroup memory (double
// buffered, one barrier per step) and writes its new alpha. Log space, f32.
//
// Emission split (as the CPU fast path, backend/cpu/phmm_fast.rs): with L = L_j^-1 and Eq. (17)'s
// mean mu_j = W_j theta + b_j, L (x - mu_j) = L x - c_j where c_j = L mu_j is computed once per
// window; per sample only L x - c_j (6 FMAs) and its squared norm remain (Eq. 16).
//
// Precision: the host subtracts one reference point r (f64) from every sample and every theta
// and folds it into the offsets (b'_j = W_j r + b_j - r), so x' and mu'_j are small numbers and
// L x' - c_j loses little to cancellation. Every RENORM steps alpha is shifted by its maximum over
// the window's states and the shift is added to a compensated (Kahan) sum, so alpha stays small
// and f32 rounding does not grow with the window length. -inf is represented by NEG (finite, so
// no inf/NaN arithmetic).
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
//   @binding(6) cfg:     this dispatch's windows are windows[base .. base + count), every model of
//                        them has `lanes` states, `per_group` windows per workgroup.
//
// Invariants: after the barrier of step t, alpha[cur * MAX_STATES + lid] + (sum + comp) =
// ln alpha_t(j) for the window of slot lid / lanes and state j = lid % lanes (NEG when
// unreachable); a window that has ended copies its alpha forward unchanged. Every invocation of a
// slot computes the same shifts and sum; loops around barriers depend only on uniform values.

const MAX_STATES: u32 = 512u;
const RENORM: u32 = 16u;
const NEG: f32 = -1.0e30;
const HALF_NEG: f32 = -5.0e29;

// Invocations per workgroup; the host creates one pipeline per value it uses.
override WG: u32 = 64u;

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

struct Cfg {
    lanes: u32,
    per_group: u32,
    count: u32,
    base: u32,
}

@group(0) @binding(0) var<storage, read> xyz: array<vec4<f32>>;
@group(0) @binding(1) var<storage, read> states: array<State>;
@group(0) @binding(2) var<storage, read> trans: array<f32>;
@group(0) @binding(3) var<storage, read> models: array<Model>;
@group(0) @binding(4) var<storage, read> windows: array<Win>;
@group(0) @binding(5) var<storage, read_write> out_buf: array<vec4<f32>>;
@group(0) @binding(6) var<uniform> cfg: Cfg;

// Lane lid's alpha at alpha[buf * MAX_STATES + lid]; WG <= MAX_STATES.
var<workgroup> alpha: array<f32, 1024>; // 2 * MAX_STATES
var<workgroup> steps_max: atomic<u32>;
var<workgroup> steps_u: u32;

// Eq. (16) with the split: ln N(x; mu_j, Sigma_j) = ln_norm_j - |L x - c_j|^2 / 2, where l0, l1
// hold L = L_j^-1 (row-major lower triangle) and ln_norm_j in l1.z.
fn emission(l0: vec4<f32>, l1: vec4<f32>, c: vec3<f32>, x: vec4<f32>) -> f32 {
    let z = vec3<f32>(
        fma(l0.x, x.x, -c.x),
        fma(l0.y, x.x, fma(l0.z, x.y, -c.y)),
        fma(l0.w, x.x, fma(l1.x, x.y, fma(l1.y, x.z, -c.z))),
    );
    return l1.z - 0.5 * dot(z, z);
}

// ln(e^a + e^b) for a, b >= NEG-ish, NEG when both are.
fn lse2(a: f32, b: f32) -> f32 {
    let hi = max(a, b);
    if (hi <= HALF_NEG) {
        return NEG;
    }
    return hi + log(1.0 + exp(min(a, b) - hi));
}

@compute @workgroup_size(WG)
fn main(
    @builtin(workgroup_id) wg: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let lanes = cfg.lanes;
    let slot = lid / lanes;
    let j = lid - slot * lanes;
    let k = (wg.y * nwg.x + wg.x) * cfg.per_group + slot;
    let valid = slot < cfg.per_group && k < cfg.count;
    let wi = cfg.base + k;
    // The slot's first lane, in alpha.
    let first = slot * lanes;

    if (lid == 0u) {
        atomicStore(&steps_max, 0u);
    }
    workgroupBarrier();

    // Per-window registers: the window, the state's L^-1, c_j = L mu_j, ln_norm, transitions.
    var w = Win(0u, 0u, 0u, 0u, vec4<f32>(0.0));
    var md = Model(0u, 0u, 0u, 0u);
    var l0 = vec4<f32>(0.0);
    var l1 = vec4<f32>(0.0);
    var c = vec3<f32>(0.0);
    var stay = NEG; // ln a_{j,j}
    var adv = NEG; // ln a_{j-1,j}
    if (valid) {
        w = windows[wi];
        md = models[w.model];
        atomicMax(&steps_max, w.len);
        let st = states[md.state_off + j];
        let th = w.theta.xyz;
        let mu = vec3<f32>(
            dot(st.w0.xyz, th) + st.w0.w,
            dot(st.w1.xyz, th) + st.w1.w,
            dot(st.w2.xyz, th) + st.w2.w,
        );
        l0 = st.l0;
        l1 = st.l1;
        c = vec3<f32>(
            l0.x * mu.x,
            l0.y * mu.x + l0.z * mu.y,
            l0.w * mu.x + l1.x * mu.y + l1.y * mu.z,
        );
        stay = trans[md.trans_off + j * (md.band + 1u)];
        if (j >= 1u && md.band >= 1u) {
            adv = trans[md.trans_off + (j - 1u) * (md.band + 1u) + 1u];
        }
    }
    workgroupBarrier();
    if (lid == 0u) {
        steps_u = atomicLoad(&steps_max);
    }
    let steps = workgroupUniformLoad(&steps_u);

    if (valid) {
        alpha[lid] = max(l1.w + emission(l0, l1, c, xyz[w.start]), NEG);
    }
    workgroupBarrier();

    var sum = 0.0;
    var comp = 0.0;
    var cur = 0u;
    for (var t = 1u; t < steps; t++) {
        let prev = cur * MAX_STATES;
        let next = (1u - cur) * MAX_STATES;
        if (valid) {
            if (t < w.len) {
                var shift = 0.0;
                if (t % RENORM == 0u) {
                    // Same loads, same order, same result in every lane of the slot.
                    shift = NEG;
                    for (var i = 0u; i < lanes; i++) {
                        shift = max(shift, alpha[prev + first + i]);
                    }
                    if (shift <= HALF_NEG) {
                        shift = 0.0;
                    }
                    // Kahan: sum + comp accumulates every shift exactly enough for f32.
                    let y = shift - comp;
                    let nsum = sum + y;
                    comp = (nsum - sum) - y;
                    sum = nsum;
                }
                var m = alpha[prev + lid] + stay;
                if (j >= 1u) {
                    m = lse2(m, alpha[prev + lid - 1u] + adv);
                }
                // Bands wider than 1 (not what training produces): the rest from memory.
                for (var d = 2u; d <= min(md.band, j); d++) {
                    let v = alpha[prev + lid - d] + trans[md.trans_off + (j - d) * (md.band + 1u) + d];
                    m = lse2(m, v);
                }
                var a = NEG;
                if (m > HALF_NEG) {
                    a = max(m - shift + emission(l0, l1, c, xyz[w.start + t]), NEG);
                }
                alpha[next + lid] = a;
            } else {
                alpha[next + lid] = alpha[prev + lid];
            }
        }
        cur = 1u - cur;
        workgroupBarrier();
    }

    if (valid && j == 0u) {
        let base = cur * MAX_STATES + first;
        var m = NEG;
        for (var i = w.first_end; i < md.states; i++) {
            m = max(m, alpha[base + i]);
        }
        var lse = NEG;
        if (m > HALF_NEG) {
            var acc = 0.0;
            for (var i = w.first_end; i < md.states; i++) {
                acc += exp(alpha[base + i] - m);
            }
            lse = m + log(acc);
        }
        // comp holds the negated rounding error of sum.
        out_buf[wi] = vec4<f32>(sum, -comp, lse, 0.0);
    }
}
