//! Prefix sums and a stable radix sort of `u32` keys with `u32` values, as CubeCL kernels (built
//! with `--features gpu`): what the tile rasteriser needs to order its (tile, splat) lists on the
//! device.
//!
//! **Scan.** Two-level and sequential within chunks: one thread per chunk of `SCAN_CHUNK`
//! counts, then one thread over the chunk sums. Simple and linear in work; the arrays it scans
//! (one count per splat, one per digit and block) are short next to the sort's.
//!
//! **Sort.** Least-significant digit first, 4 bits per pass, only over the bits the caller says
//! the keys use (a tile index needs about 12). Each pass is three launches over blocks of
//! `RADIX_BLOCK` keys: a per-block histogram of the 16 digits, a scan of the histograms laid out
//! digit-major (so the scan's output is every (digit, block)'s first slot), and a scatter where each
//! key goes to its slot plus the number of keys before it in its block with the same digit.
//! That rank is counted from the block's digits in shared memory, which keeps each pass stable,
//! and stability is what lets the sort run over several passes and keep an earlier order among
//! equal keys (depth order within a tile). It replaces a bitonic sort, which needed its input
//! padded to a power of two and log²(n)/2 passes over all of it (210 for a million entries,
//! against 3 passes of 3 launches here for tile keys).

use burn::tensor::{DType, Shape};
use burn_cubecl::cubecl::prelude::*;
use burn_cubecl::cubecl::{self, CubeCount, CubeDim, calculate_cube_count_elemwise};
use burn_cubecl::ops::numeric::{empty_device_dtype, zeros_client};
use burn_cubecl::tensor::CubeTensor;

/// Counts one scan thread adds up in sequence.
const SCAN_CHUNK: usize = 256;
/// Keys per block of a radix pass (one thread each).
const RADIX_BLOCK: u32 = 256;
const RADIX_BITS: u32 = 4;
const RADIX_BINS: u32 = 1 << RADIX_BITS;

/// A `u32` device tensor like `like`'s, zeroed or not.
pub(crate) fn u32_tensor(like: &CubeTensor, shape: Vec<usize>, zeroed: bool) -> CubeTensor {
    let shape = Shape::from(shape);
    if zeroed {
        zeros_client(like.client.clone(), like.device.clone(), shape, DType::U32)
    } else {
        empty_device_dtype(like.client.clone(), like.device.clone(), shape, DType::U32)
    }
}

fn read_u32(t: CubeTensor) -> Vec<u32> {
    burn_cubecl::ops::into_data_sync(t)
        .convert::<u32>()
        .try_to_vec()
        .expect("u32 tensor")
}

/// A 1D launch over `threads` units.
pub(crate) fn linear(client: &cubecl::client::Client, threads: usize) -> (CubeCount, CubeDim) {
    let cube_dim = CubeDim::new(client, threads.max(1));
    let cube_count = calculate_cube_count_elemwise(client, threads.max(1), cube_dim);
    (cube_count, cube_dim)
}

/// Sum of each chunk of `SCAN_CHUNK` counts.
#[cube(launch_unchecked)]
fn chunk_sum_kernel(counts: &Tensor<u32>, sums: &mut Tensor<u32>, n: u32, #[comptime] chunk: u32) {
    let c = ABSOLUTE_POS;
    let start = c * chunk as usize;
    if start >= n as usize {
        terminate!();
    }
    let end = min(start + chunk as usize, n as usize);
    let mut s = 0u32;
    for k in start..end {
        s += counts[k];
    }
    sums[c] = s;
}

/// Exclusive scan of the chunk sums in place, by one thread; `total[0]` gets the grand total.
#[cube(launch_unchecked)]
fn chunk_scan_kernel(sums: &mut Tensor<u32>, total: &mut Tensor<u32>, chunks: u32) {
    if ABSOLUTE_POS != 0 {
        terminate!();
    }
    let mut running = 0u32;
    for c in 0..chunks as usize {
        let v = sums[c];
        sums[c] = running;
        running += v;
    }
    total[0] = running;
}

/// Exclusive offsets of every count, from its chunk's offset.
#[cube(launch_unchecked)]
fn offsets_kernel(
    counts: &Tensor<u32>,
    chunk_offsets: &Tensor<u32>,
    offsets: &mut Tensor<u32>,
    n: u32,
    #[comptime] chunk: u32,
) {
    let c = ABSOLUTE_POS;
    let start = c * chunk as usize;
    if start >= n as usize {
        terminate!();
    }
    let end = min(start + chunk as usize, n as usize);
    let mut running = chunk_offsets[c];
    for k in start..end {
        offsets[k] = running;
        running += counts[k];
    }
}

/// Exclusive prefix sums of `counts [n]`, and their total as a one-element device tensor.
fn exclusive_scan_on_device(counts: &CubeTensor, n: usize) -> (CubeTensor, CubeTensor) {
    let client = &counts.client;
    let chunks = n.div_ceil(SCAN_CHUNK).max(1);
    let sums = u32_tensor(counts, vec![chunks], true);
    let total = u32_tensor(counts, vec![1], true);
    let offsets = u32_tensor(counts, vec![n.max(1)], true);
    let (count, dim) = linear(client, chunks);
    // SAFETY: chunk c reads counts [c·CHUNK, min((c+1)·CHUNK, n)) and writes sums[c], c < chunks.
    unsafe {
        chunk_sum_kernel::launch_unchecked(
            client,
            count.clone(),
            dim,
            counts.clone().into_tensor_arg(),
            sums.clone().into_tensor_arg(),
            n as u32,
            SCAN_CHUNK as u32,
        );
        let (one, one_dim) = linear(client, 1);
        chunk_scan_kernel::launch_unchecked(
            client,
            one,
            one_dim,
            sums.clone().into_tensor_arg(),
            total.clone().into_tensor_arg(),
            chunks as u32,
        );
        offsets_kernel::launch_unchecked(
            client,
            count,
            dim,
            counts.clone().into_tensor_arg(),
            sums.into_tensor_arg(),
            offsets.clone().into_tensor_arg(),
            n as u32,
            SCAN_CHUNK as u32,
        );
    }
    (offsets, total)
}

/// Exclusive prefix sums of `counts [n]` and their total (read back: it sizes what follows).
pub(crate) fn exclusive_scan(counts: &CubeTensor, n: usize) -> (CubeTensor, usize) {
    let (offsets, total) = exclusive_scan_on_device(counts, n);
    (offsets, read_u32(total)[0] as usize)
}

/// The block's digit of each key (`RADIX_BINS`, past every real digit, for slots past `len`).
#[cube]
fn block_digit(keys: &Tensor<u32>, len: u32, shift: u32, block: usize) -> u32 {
    let i = block * RADIX_BLOCK as usize + UNIT_POS_X as usize;
    let mut digit = RADIX_BINS.runtime();
    if i < len as usize {
        digit = (keys[i] >> shift) & (RADIX_BINS - 1);
    }
    digit
}

/// How many of the block's first `upto` digits equal `digit`.
#[cube]
fn count_digit(digits: &Shared<[u32]>, digit: u32, upto: usize) -> u32 {
    let mut count = 0u32;
    for j in 0..upto {
        if digits[j] == digit {
            count += 1;
        }
    }
    count
}

/// `hist [RADIX_BINS, blocks]`: how many keys of each block have each digit.
#[cube(launch_unchecked)]
fn digit_histogram_kernel(
    keys: &Tensor<u32>,
    hist: &mut Tensor<u32>,
    len: u32,
    shift: u32,
    blocks: u32,
) {
    let mut digits = Shared::<[u32]>::new_slice(RADIX_BLOCK as usize);
    let block = CUBE_POS;
    let t = UNIT_POS_X as usize;
    // Every thread reaches the barrier; idle blocks past `blocks` only hold `RADIX_BINS`.
    digits[t] = block_digit(keys, len, shift, block);
    sync_cube();
    if block < blocks as usize && t < RADIX_BINS as usize {
        hist[t * blocks as usize + block] = count_digit(&digits, t as u32, RADIX_BLOCK as usize);
    }
}

/// Moves each key and value to its digit's slot for its block plus its rank among the block's
/// earlier keys with the same digit.
#[cube(launch_unchecked)]
#[allow(clippy::too_many_arguments)]
fn radix_scatter_kernel(
    keys: &Tensor<u32>,
    values: &Tensor<u32>,
    slots: &Tensor<u32>,
    keys_out: &mut Tensor<u32>,
    values_out: &mut Tensor<u32>,
    len: u32,
    shift: u32,
    blocks: u32,
) {
    let mut digits = Shared::<[u32]>::new_slice(RADIX_BLOCK as usize);
    let block = CUBE_POS;
    let t = UNIT_POS_X as usize;
    let digit = block_digit(keys, len, shift, block);
    digits[t] = digit;
    sync_cube();
    if digit < RADIX_BINS && block < blocks as usize {
        let rank = count_digit(&digits, digit, t);
        let i = block * RADIX_BLOCK as usize + t;
        let slot = slots[digit as usize * blocks as usize + block] + rank;
        keys_out[slot as usize] = keys[i];
        values_out[slot as usize] = values[i];
    }
}

/// Sorts `len` (key, value) pairs by the low `bits` bits of the keys, stably: pairs with equal
/// keys keep their order. Takes the two tensors and returns them sorted (each pass writes fresh
/// ones; with fewer than two pairs they come back untouched).
pub(crate) fn radix_sort_pairs(
    keys: CubeTensor,
    values: CubeTensor,
    len: usize,
    bits: u32,
) -> (CubeTensor, CubeTensor) {
    let client = keys.client.clone();
    let blocks = len.div_ceil(RADIX_BLOCK as usize).max(1);
    let cube_dim = CubeDim::new_1d(RADIX_BLOCK);
    let cube_count =
        calculate_cube_count_elemwise(&client, blocks * RADIX_BLOCK as usize, cube_dim);
    let (mut keys, mut values) = (keys, values);
    let mut shift = 0;
    while shift < bits && len > 1 {
        let hist = u32_tensor(&keys, vec![RADIX_BINS as usize * blocks], false);
        let keys_out = u32_tensor(&keys, vec![len], false);
        let values_out = u32_tensor(&keys, vec![len], false);
        // SAFETY: block b's threads read keys [b·BLOCK, (b+1)·BLOCK) ∩ [0, len) and write
        // hist[d·blocks + b] for b < blocks.
        unsafe {
            digit_histogram_kernel::launch_unchecked(
                &client,
                cube_count.clone(),
                cube_dim,
                keys.clone().into_tensor_arg(),
                hist.clone().into_tensor_arg(),
                len as u32,
                shift,
                blocks as u32,
            );
        }
        let (slots, _) = exclusive_scan_on_device(&hist, RADIX_BINS as usize * blocks);
        // SAFETY: the slots are a permutation of [0, len): each (digit, block) owns as many
        // consecutive slots as the block has keys with that digit, and each key takes one.
        unsafe {
            radix_scatter_kernel::launch_unchecked(
                &client,
                cube_count.clone(),
                cube_dim,
                keys.into_tensor_arg(),
                values.into_tensor_arg(),
                slots.into_tensor_arg(),
                keys_out.clone().into_tensor_arg(),
                values_out.clone().into_tensor_arg(),
                len as u32,
                shift,
                blocks as u32,
            );
        }
        keys = keys_out;
        values = values_out;
        shift += RADIX_BITS;
    }
    (keys, values)
}

/// The bits a key below `bound` needs (at least 1).
pub(crate) fn bits_below(bound: usize) -> u32 {
    (usize::BITS - bound.saturating_sub(1).leading_zeros()).max(1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn cube_device() -> burn_cubecl::CubeDevice {
        let device = crate::compute::test_gpu("radix sort");
        let burn::backend::DispatchDevice::Cube(cube) = device.as_dispatch() else {
            panic!("not a cube device: {device:?}");
        };
        cube.clone()
    }

    #[test]
    fn sorts_pairs_stably_like_the_standard_library() {
        let device = cube_device();
        let client = device.client();
        let mut rng = rand_pcg::Pcg64::seed_from_u64(11);
        // Lengths around the block size and a larger one; keys with many repeats, so stability
        // is tested; bit widths that end mid-digit and a full word.
        for (len, bits) in [
            (1, 4),
            (255, 5),
            (256, 12),
            (257, 3),
            (70_001, 12),
            (20_000, 32),
        ] {
            let keys: Vec<u32> = (0..len)
                .map(|_| {
                    let k: u32 = rng.random();
                    if bits == 32 {
                        k % 5000 * 858_993
                    } else {
                        k % (1 << bits).min(300)
                    }
                })
                .collect();
            let values: Vec<u32> = (0..len as u32).collect();
            let upload = |v: &[u32]| crate::compute::cube::upload(&client, &device, [len], v);
            let (sorted_keys, sorted_values) =
                radix_sort_pairs(upload(&keys), upload(&values), len, bits);
            let mut expected: Vec<(u32, u32)> = keys.iter().copied().zip(values).collect();
            expected.sort_by_key(|&(k, _)| k);
            let got: Vec<(u32, u32)> = read_u32(sorted_keys)
                .into_iter()
                .zip(read_u32(sorted_values))
                .collect();
            assert_eq!(got, expected, "len {len}, {bits} bits");
        }
    }

    #[test]
    fn bits_cover_the_bound() {
        assert_eq!(bits_below(1), 1);
        assert_eq!(bits_below(2), 1);
        assert_eq!(bits_below(3), 2);
        assert_eq!(bits_below(4096), 12);
        assert_eq!(bits_below(4097), 13);
    }

    #[test]
    fn scan_gives_exclusive_offsets_and_the_total() {
        let device = cube_device();
        let client = device.client();
        let counts: Vec<u32> = (0..1000u32).map(|i| i % 7).collect();
        let t = crate::compute::cube::upload(&client, &device, [counts.len()], &counts);
        let (offsets, total) = exclusive_scan(&t, counts.len());
        let mut running = 0;
        let expected: Vec<u32> = counts
            .iter()
            .map(|c| {
                let o = running;
                running += c;
                o
            })
            .collect();
        assert_eq!(read_u32(offsets), expected);
        assert_eq!(total, running as usize);
    }
}
