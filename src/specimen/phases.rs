//! Hilbert ordering, particle phases, bonds and ITZ layers (physics reference, 6.5 and 8.2).
//!
//! A particle is aggregate iff its centre lies inside an aggregate polygon. Bonds join every
//! pair with surface gap <= bond_gap. ITZ particle layer = graph distance on the bond graph
//! from the aggregate particles, walking through mortar particles only, capped at 4 (bulk);
//! a bond's class is `ContactClass::from_layer_sum`, except that a bond between particles of
//! two different aggregates counts as ITZ 1.

use super::aggregates::point_in_polygon;
use super::packing::Grid;
use super::{Aggregate, Bonds, Phase};
use crate::error::Result;
use crate::material::ContactClass;
use rayon::prelude::*;
use std::collections::VecDeque;

/// Highest ITZ particle layer; 4 and above is bulk mortar.
pub const BULK_LAYER: u8 = 4;

/// Hilbert index of cell (x, y) on a 2^order grid.
pub fn hilbert_index(order: u32, mut x: u32, mut y: u32) -> u64 {
    let n: u32 = 1 << order;
    let mut d: u64 = 0;
    let mut s = n >> 1;
    while s > 0 {
        let rx = u32::from(x & s > 0);
        let ry = u32::from(y & s > 0);
        d += u64::from(s) * u64::from(s) * u64::from((3 * rx) ^ ry);
        if ry == 0 {
            if rx == 1 {
                x = n - 1 - x;
                y = n - 1 - y;
            }
            std::mem::swap(&mut x, &mut y);
        }
        s >>= 1;
    }
    d
}

/// Permutation that sorts points along a Hilbert curve over the box (ties by index).
pub fn hilbert_order(x: &[f64], y: &[f64], width: f64, height: f64) -> Vec<usize> {
    const ORDER: u32 = 16;
    let side = width.max(height);
    let scale = ((1u32 << ORDER) - 1) as f64 / side;
    let keys: Vec<u64> = x
        .iter()
        .zip(y)
        .map(|(&xi, &yi)| {
            let gx = (xi * scale).clamp(0.0, ((1u32 << ORDER) - 1) as f64) as u32;
            let gy = (yi * scale).clamp(0.0, ((1u32 << ORDER) - 1) as f64) as u32;
            hilbert_index(ORDER, gx, gy)
        })
        .collect();
    let mut idx: Vec<usize> = (0..x.len()).collect();
    idx.sort_by_key(|&i| (keys[i], i));
    idx
}

/// Phase and aggregate id of each particle.
pub fn assign_phases(
    x: &[f64],
    y: &[f64],
    aggregates: &[Aggregate],
    width: f64,
    height: f64,
) -> Result<(Vec<Phase>, Vec<i32>)> {
    let n = x.len();
    let mut agg_id = vec![-1i32; n];
    if !aggregates.is_empty() && n > 0 {
        let r_top = aggregates.iter().map(|a| a.radius).fold(0.0, f64::max);
        let mut grid = Grid::new(0.0, 0.0, width, height, r_top.max(1e-9))?;
        for (k, a) in aggregates.iter().enumerate() {
            grid.insert(k as u32, a.centre[0], a.centre[1]);
        }
        agg_id = (0..n)
            .into_par_iter()
            .map(|i| {
                let mut hit = -1i32;
                grid.for_near(x[i], y[i], |k| {
                    let a = &aggregates[k as usize];
                    let p = [x[i], y[i]];
                    if hit < 0
                        && (p[0] - a.centre[0]).hypot(p[1] - a.centre[1]) <= a.radius
                        && point_in_polygon(p, &a.vertices)
                    {
                        hit = a.id as i32;
                    }
                });
                hit
            })
            .collect();
    }
    let phase = agg_id.iter().map(|&a| Phase::of_aggregate_id(a)).collect();
    Ok((phase, agg_id))
}

/// All pairs i < j with surface gap <= `gap`, sorted by (i, j).
pub fn bond_pairs(
    x: &[f64],
    y: &[f64],
    r: &[f64],
    gap: f64,
    width: f64,
    height: f64,
) -> Result<(Vec<u32>, Vec<u32>)> {
    let r_max = r.iter().copied().fold(0.0, f64::max);
    let mut grid = Grid::new(0.0, 0.0, width, height, (2.0 * r_max + gap).max(1e-12))?;
    for i in 0..x.len() {
        grid.insert(i as u32, x[i], y[i]);
    }
    let lists: Vec<Vec<u32>> = (0..x.len())
        .into_par_iter()
        .map(|i| {
            let mut v = Vec::new();
            grid.for_near(x[i], y[i], |j| {
                let ju = j as usize;
                if ju > i {
                    let g = (x[ju] - x[i]).hypot(y[ju] - y[i]) - r[i] - r[ju];
                    if g <= gap {
                        v.push(j);
                    }
                }
            });
            v.sort_unstable();
            v
        })
        .collect();
    let total: usize = lists.iter().map(Vec::len).sum();
    let (mut bi, mut bj) = (Vec::with_capacity(total), Vec::with_capacity(total));
    for (i, l) in lists.into_iter().enumerate() {
        for j in l {
            bi.push(i as u32);
            bj.push(j);
        }
    }
    Ok((bi, bj))
}

/// The bond graph of `n` particles as CSR: particle p's bonded neighbours are
/// `adj[start[p]..start[p + 1]]`, in bond order.
pub fn bond_adjacency(n: usize, bond_i: &[u32], bond_j: &[u32]) -> (Vec<usize>, Vec<u32>) {
    let mut start = vec![0usize; n + 1];
    for (&i, &j) in bond_i.iter().zip(bond_j) {
        start[i as usize + 1] += 1;
        start[j as usize + 1] += 1;
    }
    for k in 0..n {
        start[k + 1] += start[k];
    }
    let mut fill = start.clone();
    let mut adj = vec![0u32; start[n]];
    for (&i, &j) in bond_i.iter().zip(bond_j) {
        adj[fill[i as usize]] = j;
        fill[i as usize] += 1;
        adj[fill[j as usize]] = i;
        fill[j as usize] += 1;
    }
    (start, adj)
}

/// ITZ layer of every particle: 0 for aggregate, BFS distance through mortar on the bond
/// graph from the aggregate particles, capped at [`BULK_LAYER`].
pub fn itz_layers(n: usize, bond_i: &[u32], bond_j: &[u32], phase: &[Phase]) -> Vec<u8> {
    let (start, adj) = bond_adjacency(n, bond_i, bond_j);
    let mut layer = vec![BULK_LAYER; n];
    let mut queue = VecDeque::new();
    for (p, ph) in phase.iter().enumerate() {
        if *ph == Phase::Aggregate {
            layer[p] = 0;
            queue.push_back(p);
        }
    }
    while let Some(p) = queue.pop_front() {
        let next = layer[p] + 1;
        if next >= BULK_LAYER {
            continue;
        }
        for &q in &adj[start[p]..start[p + 1]] {
            let q = q as usize;
            if phase[q] == Phase::Mortar && layer[q] > next {
                layer[q] = next;
                queue.push_back(q);
            }
        }
    }
    layer
}

/// Class of every bond from the layers (layer-sum rule, different aggregates = ITZ 1).
pub fn classify(bond_i: Vec<u32>, bond_j: Vec<u32>, layer: &[u8], agg_id: &[i32]) -> Bonds {
    let class = bond_i
        .iter()
        .zip(&bond_j)
        .map(|(&i, &j)| {
            let (i, j) = (i as usize, j as usize);
            if layer[i] == 0 && layer[j] == 0 && agg_id[i] != agg_id[j] {
                ContactClass::Itz1
            } else {
                ContactClass::from_layer_sum(layer[i], layer[j])
            }
        })
        .collect();
    Bonds {
        i: bond_i,
        j: bond_j,
        class,
    }
}
