//! Latent files: what `tactalign encode` writes and the alignment stages read.
//!
//! A safetensors file with four tensors of `N` rows:
//! - `latents`: `float32 (N, d)`
//! - `episode_index`, `frame_index`, `fingertip`: `int64 (N)`, where the row came
//!   from (`fingertip` is the slot in `metadata.fingers`)
//!
//! and string metadata: `embodiment`, `fingers` (comma-separated), `dataset`,
//! `encoder` (paths as given). Python reads it with `safetensors.numpy.load_file`.

use std::collections::HashMap;
use std::path::Path;

use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use tactalign_data::preprocess::WindowIndex;

use crate::error::{ModelError, Result};
use crate::fs::write_atomic;

/// Latents with the origin of every row.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Latents {
    /// `d`.
    pub dim: usize,
    /// `(N, d)` values.
    pub values: Vec<f32>,
    /// `N` origins.
    pub index: Vec<WindowIndex>,
    /// String metadata (see the module docs).
    pub metadata: HashMap<String, String>,
}

impl Latents {
    /// `N`.
    pub fn len(&self) -> usize {
        self.index.len()
    }

    /// True when there are no rows.
    pub fn is_empty(&self) -> bool {
        self.index.is_empty()
    }

    /// Row `i`.
    pub fn row(&self, i: usize) -> Option<&[f32]> {
        self.values.get(i * self.dim..(i + 1) * self.dim)
    }

    /// Writes the file atomically; latents holding NaN or infinity are refused and
    /// nothing is written (they come from a model or statistics gone wrong).
    pub fn save(&self, path: &Path) -> Result<()> {
        if let Some(i) = self.values.iter().position(|v| !v.is_finite()) {
            return Err(ModelError::Input {
                reason: format!(
                    "tensor \"latents\": row {}, column {} is {}; refusing to write non-finite latents",
                    i / self.dim.max(1),
                    i % self.dim.max(1),
                    self.values[i]
                ),
                path: path.into(),
            });
        }
        let n = self.len();
        let as_bytes = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
        let column =
            |f: fn(&WindowIndex) -> i64| self.index.iter().flat_map(|w| f(w).to_le_bytes()).collect::<Vec<u8>>();
        let latents = as_bytes(&self.values);
        let episode = column(|w| i64::from(w.episode));
        let frame = column(|w| i64::from(w.frame));
        let finger = column(|w| i64::from(w.finger));
        let err = |e: safetensors::SafeTensorError| ModelError::Record { reason: e.to_string(), path: path.into() };
        let views = vec![
            ("latents", TensorView::new(Dtype::F32, vec![n, self.dim], &latents).map_err(err)?),
            ("episode_index", TensorView::new(Dtype::I64, vec![n], &episode).map_err(err)?),
            ("frame_index", TensorView::new(Dtype::I64, vec![n], &frame).map_err(err)?),
            ("fingertip", TensorView::new(Dtype::I64, vec![n], &finger).map_err(err)?),
        ];
        let bytes = safetensors::serialize(views, Some(self.metadata.clone())).map_err(err)?;
        write_atomic(path, &bytes)
    }

    /// Reads a file written by [`Latents::save`] (or by anyone in its layout).
    pub fn load(path: &Path) -> Result<Self> {
        let bytes = crate::fs::read_file(path, crate::fs::MAX_TENSOR_FILE_BYTES)?;
        let bad = |reason: String| ModelError::Input { reason, path: path.into() };
        let file = SafeTensors::deserialize(&bytes).map_err(|e| bad(format!("not a safetensors file: {e}")))?;
        let (_, header) = SafeTensors::read_metadata(&bytes).map_err(|e| bad(e.to_string()))?;
        let tensor = |name: &str, dtype: Dtype, rank: usize| -> Result<TensorView<'_>> {
            let t = file.tensor(name).map_err(|_| bad(format!("tensor {name:?} missing")))?;
            if t.dtype() != dtype || t.shape().len() != rank {
                return Err(bad(format!(
                    "tensor {name:?} is {:?} {:?}, expected {dtype:?} of rank {rank}",
                    t.dtype(),
                    t.shape()
                )));
            }
            Ok(t)
        };
        let latents = tensor("latents", Dtype::F32, 2)?;
        let (n, dim) = (latents.shape()[0], latents.shape()[1]);
        let values: Vec<f32> =
            latents.data().chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
        let mut columns = Vec::with_capacity(3);
        for name in ["episode_index", "frame_index", "fingertip"] {
            let t = tensor(name, Dtype::I64, 1)?;
            if t.shape()[0] != n {
                return Err(bad(format!("tensor {name:?} has {} rows, latents has {n}", t.shape()[0])));
            }
            let col: Vec<i64> =
                t.data().chunks_exact(8).map(|b| i64::from_le_bytes(b.try_into().unwrap_or([0; 8]))).collect();
            columns.push(col);
        }
        let index = (0..n)
            .map(|i| -> Result<WindowIndex> {
                let out_of_range =
                    |c: usize, name: &str| bad(format!("row {i}: {name} = {} out of range", columns[c][i]));
                Ok(WindowIndex {
                    episode: columns[0][i].try_into().map_err(|_| out_of_range(0, "episode_index"))?,
                    frame: columns[1][i].try_into().map_err(|_| out_of_range(1, "frame_index"))?,
                    finger: columns[2][i].try_into().map_err(|_| out_of_range(2, "fingertip"))?,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        if values.iter().any(|v| !v.is_finite()) {
            return Err(bad("tensor \"latents\" holds NaN or infinite values".into()));
        }
        Ok(Self { dim, values, index, metadata: header.metadata().clone().unwrap_or_default() })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("l.safetensors");
        let latents = Latents {
            dim: 2,
            values: vec![1.0, -2.0, 0.5, 3.0],
            index: vec![
                WindowIndex { episode: 0, frame: 4, finger: 1 },
                WindowIndex { episode: 2, frame: 9, finger: 3 },
            ],
            metadata: HashMap::from([("embodiment".to_string(), "robot".to_string())]),
        };
        latents.save(&path).unwrap();
        assert_eq!(Latents::load(&path).unwrap(), latents);
        let poisoned = Latents { values: vec![1.0, f32::NAN, 0.5, 3.0], ..latents.clone() };
        let err = poisoned.save(&path).unwrap_err().to_string();
        assert!(err.contains("row 0, column 1 is NaN"), "{err}");
        assert_eq!(Latents::load(&path).unwrap(), latents, "the file written before is kept");
        std::fs::write(&path, b"nonsense").unwrap();
        assert!(Latents::load(&path).unwrap_err().to_string().contains("l.safetensors"));
    }
}
