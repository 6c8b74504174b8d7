// PSM search: score every subsequence [a, a + len) and keep each tile's best K.
// GPU twin of src/backend/cpu/psm_search.rs; the host side is src/backend/gpu/psm_search.rs.
//
// Work is integer only. The host turns each model's 2^Ns mask scores (Psm::score_mask, f64)
// into u32 ranks (higher score = higher rank, equal scores = equal rank), so ordering by
// (rank desc, start asc, len asc) here is exactly the CPU contract (score desc, start asc,
// end asc) and the host maps ranks back to the f64 scores.
//
// Buffer layout (all u32 unless said otherwise):
//   @binding(0) prefix: array<u32>, T + 1 entries; prefix[k] = events in samples 0..k.
//   @binding(1) ranks:  array<u32>, every model's rank table back to back; model m's table
//                       starts at models[m].table_off and has 2^ns entries indexed by mask.
//   @binding(2) models: array<Model>, one per model (ns, min_len, max_len, k, table_off).
//   @binding(3) pass:   uniform Pass (this dispatch's sub-grid, see below).
//   @binding(4) out:    array<vec2<u32>>, k_stride entries per workgroup of this dispatch, at
//                       ((z * ny + y) * nx + x) * k_stride with (x, y, z) = workgroup_id;
//                       entry = (rank + 1, (start - tile_start) << 16 | (len - chunk_len0)),
//                       best first; (0, 0xffffffff) marks an empty slot.
//
// Grid: workgroup (x, y, z) of a dispatch covers starts tile_start = (x0 + x) * 256 + 0..255,
// lengths chunk_len0 = len_base + (y0 + y) * lchunk + 0..lchunk-1, model z0 + z.
// Invocation i owns start tile_start + i and, in round r, lengths chunk_len0 + r*G + 0..G-1.
//
// Invariants:
//   * cand[0..wg_count) holds every candidate of this tile seen so far that is better than
//     (thr_rank, thr_lo); everything dropped is worse than the tile's K-th best so far.
//   * At the start of a round wg_count <= CAP - 256 * G, so a round's appends never overflow;
//     when wg_count exceeds that after a round, the buffer is bitonic-sorted (best first),
//     truncated to K, and the threshold becomes the K-th entry.
//   * Loop bounds and every branch around a barrier depend only on uniform values.

const WG: u32 = 256u; // backend::shared::TILE_STARTS (checked by tests/shaders.rs)
const G: u32 = 4u;
const CAP: u32 = 2048u;
const EMPTY_LO: u32 = 0xffffffffu;

struct Model {
    ns: u32,
    min_len: u32,
    max_len: u32,
    k: u32,
    table_off: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

struct Pass {
    t: u32,         // samples in the observation
    len_base: u32,  // smallest length of y chunk 0
    lchunk: u32,    // lengths per y chunk (<= 65536)
    k_stride: u32,  // output slots per workgroup (>= every model's k, <= 256)
    x0: u32,        // first start tile of this dispatch
    y0: u32,        // first length chunk of this dispatch
    z0: u32,        // first model of this dispatch
    nx: u32,        // workgroups in x of this dispatch
    ny: u32,        // workgroups in y of this dispatch
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<storage, read> prefix: array<u32>;
@group(0) @binding(1) var<storage, read> ranks: array<u32>;
@group(0) @binding(2) var<storage, read> models: array<Model>;
@group(0) @binding(3) var<uniform> pass_: Pass;
@group(0) @binding(4) var<storage, read_write> out_buf: array<vec2<u32>>;

var<workgroup> cand_rank: array<u32, CAP>;
var<workgroup> cand_lo: array<u32, CAP>;
var<workgroup> wg_count: atomic<u32>;
var<workgroup> count_u: u32;
var<workgroup> thr_rank: u32;
var<workgroup> thr_lo: u32;

// a ranks strictly before b: higher rank, then smaller (start, len) code.
fn better(ra: u32, la: u32, rb: u32, lb: u32) -> bool {
    return ra > rb || (ra == rb && la < lb);
}

// Sort cand[0..size) best first (size a power of two >= 2); slots [n, size) are emptied first.
fn bitonic(n: u32, size: u32, lid: u32) {
    for (var i = n + lid; i < size; i += WG) {
        cand_rank[i] = 0u;
        cand_lo[i] = EMPTY_LO;
    }
    workgroupBarrier();
    for (var k = 2u; k <= size; k <<= 1u) {
        for (var j = k >> 1u; j > 0u; j >>= 1u) {
            for (var p = lid; p < size / 2u; p += WG) {
                let i = ((p & ~(j - 1u)) << 1u) | (p & (j - 1u));
                let l = i | j;
                let ra = cand_rank[i];
                let la = cand_lo[i];
                let rb = cand_rank[l];
                let lb = cand_lo[l];
                let best_first = (i & k) == 0u;
                if (best_first == better(rb, lb, ra, la)) {
                    cand_rank[i] = rb;
                    cand_lo[i] = lb;
                    cand_rank[l] = ra;
                    cand_lo[l] = la;
                }
            }
            workgroupBarrier();
        }
    }
}

fn pow2_at_least(n: u32) -> u32 {
    var s = 2u;
    while (s < n) {
        s <<= 1u;
    }
    return s;
}

@compute @workgroup_size(WG)
fn main(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let m = models[pass_.z0 + wg.z];
    let t = pass_.t;
    let tile_start = (pass_.x0 + wg.x) * WG;
    let chunk_len0 = pass_.len_base + (pass_.y0 + wg.y) * pass_.lchunk;
    // Lengths of this tile: [lo_len, hi_len] (empty when hi_len < lo_len).
    let lo_len = max(chunk_len0, m.min_len);
    let hi_len = min(min(chunk_len0 + pass_.lchunk - 1u, m.max_len), t);
    let a = tile_start + lid;
    let k = m.k;

    if (lid == 0u) {
        atomicStore(&wg_count, 0u);
        thr_rank = 0u;
        thr_lo = EMPTY_LO;
    }
    workgroupBarrier();

    var rounds = 0u;
    if (hi_len >= lo_len && tile_start + lo_len <= t) {
        rounds = (hi_len - lo_len + G) / G;
    }
    for (var r = 0u; r < rounds; r++) {
        let tr = thr_rank;
        let tl = thr_lo;
        for (var g = 0u; g < G; g++) {
            let len = lo_len + r * G + g;
            if (len <= hi_len && a + len <= t) {
                // Bin boundaries: off_i = ceil(i (len - 1) / ns), off_ns = len.
                let l1 = len - 1u;
                var mask = 0u;
                var lo_c = prefix[a];
                for (var i = 0u; i < m.ns; i++) {
                    var off = len;
                    if (i + 1u < m.ns) {
                        off = ((i + 1u) * l1 + m.ns - 1u) / m.ns;
                    }
                    let hi_c = prefix[a + off];
                    mask |= select(0u, 1u << i, hi_c != lo_c);
                    lo_c = hi_c;
                }
                let rank1 = ranks[m.table_off + mask] + 1u;
                let code = (lid << 16u) | (len - chunk_len0);
                if (better(rank1, code, tr, tl)) {
                    let slot = atomicAdd(&wg_count, 1u);
                    cand_rank[slot] = rank1;
                    cand_lo[slot] = code;
                }
            }
        }
        workgroupBarrier();
        if (lid == 0u) {
            count_u = atomicLoad(&wg_count);
        }
        let n = workgroupUniformLoad(&count_u);
        if (n > CAP - WG * G) {
            bitonic(n, pow2_at_least(n), lid);
            if (lid == 0u) {
                atomicStore(&wg_count, k);
                thr_rank = cand_rank[k - 1u];
                thr_lo = cand_lo[k - 1u];
            }
            workgroupBarrier();
        }
    }

    if (lid == 0u) {
        count_u = atomicLoad(&wg_count);
    }
    let n = workgroupUniformLoad(&count_u);
    // Only the filled prefix needs sorting; slots from min(n, k) on are written empty.
    if (n > 1u) {
        bitonic(n, pow2_at_least(n), lid);
    }
    let base = ((wg.z * pass_.ny + wg.y) * pass_.nx + wg.x) * pass_.k_stride;
    for (var i = lid; i < pass_.k_stride; i += WG) {
        var e = vec2<u32>(0u, EMPTY_LO);
        if (i < k && i < n) {
            e = vec2<u32>(cand_rank[i], cand_lo[i]);
        }
        out_buf[base + i] = e;
    }
}
