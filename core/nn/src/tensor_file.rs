//! Small helpers over the `safetensors` format: build a file from f32/f64/u64 tensors and a
//! string metadata map, and read tensors back with dtype and shape checks. Used by the actor
//! model file and by training checkpoints. Errors ([`TensorError`]) name the tensor, not the
//! file; callers add the file name.

use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use safetensors::SafeTensorError;
use std::collections::{BTreeMap, HashMap};

/// A tensor file that cannot be built or read, or a tensor that is missing or of the wrong
/// dtype or shape.
#[derive(Debug, thiserror::Error)]
pub enum TensorError {
    #[error("not a valid safetensors file ({})", describe(.0))]
    Invalid(#[source] SafeTensorError),
    #[error("tensor {name}: {source:?}")]
    View {
        name: String,
        #[source]
        source: SafeTensorError,
    },
    #[error("serializing: {0:?}")]
    Serialize(#[source] SafeTensorError),
    #[error("tensor '{0}' is missing")]
    Missing(String),
    #[error("tensor '{name}' has dtype {got:?}, expected {want:?}")]
    Dtype {
        name: String,
        got: Dtype,
        want: Dtype,
    },
    #[error("tensor '{name}' has shape {got:?}, expected {want:?}")]
    Shape {
        name: String,
        got: Vec<usize>,
        want: Vec<usize>,
    },
}

/// The result of reading or building a tensor file.
pub type TensorResult<T> = Result<T, TensorError>;

/// Tensors and metadata to be written as one safetensors file.
#[derive(Debug, Default)]
pub struct TensorWriter {
    tensors: Vec<(String, Dtype, Vec<usize>, Vec<u8>)>,
    pub metadata: BTreeMap<String, String>,
}

impl TensorWriter {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn f32(&mut self, name: &str, shape: &[usize], data: &[f32]) {
        debug_assert_eq!(shape.iter().product::<usize>(), data.len());
        let bytes = data.iter().flat_map(|x| x.to_le_bytes()).collect();
        self.tensors
            .push((name.to_string(), Dtype::F32, shape.to_vec(), bytes));
    }

    pub fn f64(&mut self, name: &str, shape: &[usize], data: &[f64]) {
        debug_assert_eq!(shape.iter().product::<usize>(), data.len());
        let bytes = data.iter().flat_map(|x| x.to_le_bytes()).collect();
        self.tensors
            .push((name.to_string(), Dtype::F64, shape.to_vec(), bytes));
    }

    pub fn u64(&mut self, name: &str, shape: &[usize], data: &[u64]) {
        debug_assert_eq!(shape.iter().product::<usize>(), data.len());
        let bytes = data.iter().flat_map(|x| x.to_le_bytes()).collect();
        self.tensors
            .push((name.to_string(), Dtype::U64, shape.to_vec(), bytes));
    }

    /// The file's bytes.
    pub fn serialize(&self) -> TensorResult<Vec<u8>> {
        let mut views = Vec::with_capacity(self.tensors.len());
        for (name, dtype, shape, bytes) in &self.tensors {
            let v = TensorView::new(*dtype, shape.clone(), bytes).map_err(|source| {
                TensorError::View {
                    name: name.clone(),
                    source,
                }
            })?;
            views.push((name.clone(), v));
        }
        let meta: HashMap<String, String> = self
            .metadata
            .iter()
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect();
        safetensors::serialize(views, &Some(meta)).map_err(TensorError::Serialize)
    }
}

/// A parsed safetensors file.
pub struct TensorReader<'a> {
    st: SafeTensors<'a>,
    pub metadata: BTreeMap<String, String>,
}

impl<'a> TensorReader<'a> {
    /// Parses the header (the bytes stay borrowed).
    pub fn parse(bytes: &'a [u8]) -> TensorResult<Self> {
        let (_, meta) = SafeTensors::read_metadata(bytes).map_err(TensorError::Invalid)?;
        let metadata = meta
            .metadata()
            .as_ref()
            .map(|m| m.iter().map(|(k, v)| (k.clone(), v.clone())).collect())
            .unwrap_or_default();
        let st = SafeTensors::deserialize(bytes).map_err(TensorError::Invalid)?;
        Ok(TensorReader { st, metadata })
    }

    /// Names of all tensors, sorted.
    pub fn names(&self) -> Vec<String> {
        let mut n: Vec<String> = self.st.names().into_iter().cloned().collect();
        n.sort();
        n
    }

    pub fn has(&self, name: &str) -> bool {
        self.st.tensor(name).is_ok()
    }

    /// Shape of a tensor, or an error if it is missing.
    pub fn shape(&self, name: &str) -> TensorResult<Vec<usize>> {
        self.view(name).map(|v| v.shape().to_vec())
    }

    fn view(&self, name: &str) -> TensorResult<TensorView<'a>> {
        self.st
            .tensor(name)
            .map_err(|_| TensorError::Missing(name.to_string()))
    }

    fn raw(
        &self,
        name: &str,
        dtype: Dtype,
        shape: Option<&[usize]>,
    ) -> TensorResult<(Vec<usize>, &'a [u8])> {
        let v = self.view(name)?;
        if v.dtype() != dtype {
            return Err(TensorError::Dtype {
                name: name.to_string(),
                got: v.dtype(),
                want: dtype,
            });
        }
        let s = v.shape().to_vec();
        if let Some(want) = shape {
            if s != want {
                return Err(TensorError::Shape {
                    name: name.to_string(),
                    got: s,
                    want: want.to_vec(),
                });
            }
        }
        Ok((s, v.data()))
    }

    /// An f32 tensor; with `shape` it must have exactly that shape.
    pub fn f32(&self, name: &str, shape: Option<&[usize]>) -> TensorResult<(Vec<usize>, Vec<f32>)> {
        let (s, d) = self.raw(name, Dtype::F32, shape)?;
        let v = d
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        Ok((s, v))
    }

    /// An f64 tensor; with `shape` it must have exactly that shape.
    pub fn f64(&self, name: &str, shape: Option<&[usize]>) -> TensorResult<(Vec<usize>, Vec<f64>)> {
        let (s, d) = self.raw(name, Dtype::F64, shape)?;
        let v = d
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]))
            .collect();
        Ok((s, v))
    }

    /// A u64 tensor; with `shape` it must have exactly that shape.
    pub fn u64(&self, name: &str, shape: Option<&[usize]>) -> TensorResult<(Vec<usize>, Vec<u64>)> {
        let (s, d) = self.raw(name, Dtype::U64, shape)?;
        let v = d
            .chunks_exact(8)
            .map(|c| u64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]))
            .collect();
        Ok((s, v))
    }
}

fn describe(e: &SafeTensorError) -> String {
    use safetensors::SafeTensorError as E;
    match e {
        E::HeaderTooSmall => "file too short for a header".into(),
        E::HeaderTooLarge => "header length too large".into(),
        E::InvalidHeaderLength => "header length exceeds the file: truncated?".into(),
        E::MetadataIncompleteBuffer => "tensor data exceeds the file: truncated?".into(),
        E::InvalidHeader | E::InvalidHeaderStart | E::InvalidHeaderDeserialization => {
            "header is not valid JSON".into()
        }
        other => format!("{other:?}"),
    }
}
