//! The baked glTF's binary data: every buffer of the input merged into one `.bin`, external
//! images embedded in it, and accessors read and appended at the level of raw elements.
//!
//! Raw bytes, not decoded values: an attribute gathered through the vertex map of generated
//! UVs keeps its component type, normalization and bit pattern, so POSITION, NORMAL,
//! TEXCOORD_0, COLOR_n, JOINTS_n, … of the baked file are the input's, only reordered.

use anyhow::{anyhow, bail, Context as _, Result};
use serde_json::{json, Value};

/// `ARRAY_BUFFER` and `ELEMENT_ARRAY_BUFFER`, the bufferView targets of vertex attributes and
/// indices.
pub(super) const ARRAY_BUFFER: u32 = 34962;
pub(super) const ELEMENT_ARRAY_BUFFER: u32 = 34963;
pub(super) const FLOAT: u32 = 5126;
const UNSIGNED_SHORT: u32 = 5123;
const UNSIGNED_INT: u32 = 5125;

/// The one buffer of the baked document, growing as accessors are appended.
pub(super) struct Bin {
    pub bytes: Vec<u8>,
}

/// `doc[key][index]`, or an error naming it (the loader has checked the document, so this
/// fails only on files the `gltf` crate accepts but we read further than it does).
pub(super) fn item<'a>(doc: &'a Value, key: &str, index: usize) -> Result<&'a Value> {
    doc.get(key)
        .and_then(|a| a.get(index))
        .ok_or_else(|| anyhow!("{key}[{index}] does not exist"))
}

fn usize_of(v: &Value, key: &str) -> Option<usize> {
    v.get(key).and_then(Value::as_u64).map(|x| x as usize)
}

fn push(doc: &mut Value, key: &str, value: Value) -> usize {
    if !doc.get(key).is_some_and(Value::is_array) {
        doc[key] = json!([]);
    }
    let array = doc[key].as_array_mut().expect("just made an array");
    array.push(value);
    array.len() - 1
}

impl Bin {
    /// Concatenates `buffers` (the input's, in order, each padded to 4 bytes so accessor
    /// alignment inside it survives) and points every bufferView of `doc` at the result,
    /// which becomes the document's only buffer.
    pub fn merge(doc: &mut Value, buffers: &[gltf::buffer::Data]) -> Result<Self> {
        let mut bytes = Vec::new();
        let mut base = Vec::with_capacity(buffers.len());
        for data in buffers {
            base.push(bytes.len());
            bytes.extend_from_slice(data);
            pad4(&mut bytes);
        }
        if let Some(views) = doc.get_mut("bufferViews").and_then(Value::as_array_mut) {
            for (i, view) in views.iter_mut().enumerate() {
                let buffer = usize_of(view, "buffer")
                    .filter(|&b| b < base.len())
                    .ok_or_else(|| anyhow!("bufferViews[{i}] names no buffer of the file"))?;
                let offset = usize_of(view, "byteOffset").unwrap_or(0);
                view["buffer"] = json!(0);
                view["byteOffset"] = json!(base[buffer] + offset);
            }
        }
        Ok(Self { bytes })
    }

    /// Appends `data` as a new bufferView of `doc` and returns its index.
    pub fn push_view(
        &mut self,
        doc: &mut Value,
        data: &[u8],
        stride: Option<usize>,
        target: Option<u32>,
    ) -> usize {
        let mut view =
            json!({ "buffer": 0, "byteOffset": self.bytes.len(), "byteLength": data.len() });
        if let Some(s) = stride {
            view["byteStride"] = json!(s);
        }
        if let Some(t) = target {
            view["target"] = json!(t);
        }
        self.bytes.extend_from_slice(data);
        pad4(&mut self.bytes);
        push(doc, "bufferViews", view)
    }

    /// Appends `elements` (packed, `raw.element` bytes each) as an accessor shaped like
    /// `raw`, with min/max when `bounds` (required on POSITION, kept where the input had
    /// them). Vertex attributes are padded to 4-byte strides as glTF requires.
    pub fn push_attribute(
        &mut self,
        doc: &mut Value,
        raw: &RawAccessor,
        elements: &[u8],
        bounds: bool,
    ) -> usize {
        let count = elements.len() / raw.element;
        let stride = raw.element.next_multiple_of(4);
        let data: Vec<u8> = if stride == raw.element {
            elements.to_vec()
        } else {
            elements
                .chunks_exact(raw.element)
                .flat_map(|e| {
                    e.iter()
                        .copied()
                        .chain(std::iter::repeat(0).take(stride - e.len()))
                })
                .collect()
        };
        let view = self.push_view(
            doc,
            &data,
            (stride != raw.element).then_some(stride),
            Some(ARRAY_BUFFER),
        );
        let mut accessor = json!({
            "bufferView": view,
            "componentType": raw.component_type,
            "count": count,
            "type": raw.kind,
        });
        if raw.normalized {
            accessor["normalized"] = json!(true);
        }
        if bounds && count > 0 {
            let (min, max) = raw.bounds(elements);
            accessor["min"] = json!(min);
            accessor["max"] = json!(max);
        }
        push(doc, "accessors", accessor)
    }

    /// Appends `uvs` as a float VEC2 vertex attribute.
    pub fn push_uvs(&mut self, doc: &mut Value, uvs: &[glam::Vec2]) -> usize {
        let bytes: Vec<u8> = uvs
            .iter()
            .flat_map(|uv| uv.to_array())
            .flat_map(f32::to_le_bytes)
            .collect();
        let view = self.push_view(doc, &bytes, None, Some(ARRAY_BUFFER));
        let accessor = json!({ "bufferView": view, "componentType": FLOAT, "count": uvs.len(), "type": "VEC2" });
        push(doc, "accessors", accessor)
    }

    /// Appends a triangle list's indices, as 16-bit where every index fits below the 16-bit
    /// primitive-restart value glTF reserves, else 32-bit.
    pub fn push_indices(&mut self, doc: &mut Value, indices: &[u32]) -> usize {
        let short = indices.iter().all(|&i| i < u32::from(u16::MAX));
        let bytes: Vec<u8> = if short {
            indices
                .iter()
                .flat_map(|&i| (i as u16).to_le_bytes())
                .collect()
        } else {
            indices.iter().flat_map(|&i| i.to_le_bytes()).collect()
        };
        let view = self.push_view(doc, &bytes, None, Some(ELEMENT_ARRAY_BUFFER));
        let component_type = if short { UNSIGNED_SHORT } else { UNSIGNED_INT };
        let accessor = json!({ "bufferView": view, "componentType": component_type, "count": indices.len(), "type": "SCALAR" });
        push(doc, "accessors", accessor)
    }

    /// Accessor `index` of `doc` as packed raw elements (sparse substitution applied, zeros
    /// where it has no bufferView, as glTF says).
    pub fn read(&self, doc: &Value, index: usize) -> Result<RawAccessor> {
        let what = || format!("accessors[{index}]");
        let a = item(doc, "accessors", index)?;
        let component_type = usize_of(a, "componentType").unwrap_or(0) as u32;
        let size = component_size(component_type)
            .ok_or_else(|| anyhow!("{}: unknown componentType", what()))?;
        let kind = a
            .get("type")
            .and_then(Value::as_str)
            .unwrap_or("")
            .to_string();
        let components = match kind.as_str() {
            "SCALAR" => 1,
            "VEC2" => 2,
            "VEC3" => 3,
            "VEC4" => 4,
            _ => bail!("{}: type '{kind}' is not a vertex attribute's", what()),
        };
        let count = usize_of(a, "count").unwrap_or(0);
        let mut raw = RawAccessor {
            component_type,
            components,
            element: components * size,
            kind,
            normalized: a
                .get("normalized")
                .and_then(Value::as_bool)
                .unwrap_or(false),
            has_bounds: a.get("min").is_some() && a.get("max").is_some(),
            bytes: Vec::new(),
        };
        raw.bytes = match usize_of(a, "bufferView") {
            Some(v) => {
                let offset = usize_of(a, "byteOffset").unwrap_or(0);
                self.elements(doc, v, offset, raw.element, count)
                    .with_context(what)?
            }
            None => {
                let bytes = count
                    .checked_mul(raw.element)
                    .ok_or_else(|| anyhow::anyhow!("its count {count} overflows a byte length"))
                    .with_context(what)?;
                vec![0; bytes]
            }
        };
        if let Some(sparse) = a.get("sparse") {
            self.apply_sparse(doc, sparse, &mut raw)
                .with_context(what)?;
        }
        Ok(raw)
    }

    /// `count` elements of `element` bytes from bufferView `view`, starting `offset` bytes
    /// in, at the view's stride.
    fn elements(
        &self,
        doc: &Value,
        view: usize,
        offset: usize,
        element: usize,
        count: usize,
    ) -> Result<Vec<u8>> {
        let v = item(doc, "bufferViews", view)?;
        let too_short = || anyhow::anyhow!("bufferViews[{view}] is too short for its accessor");
        let view_offset = usize_of(v, "byteOffset").unwrap_or(0);
        let length = usize_of(v, "byteLength").unwrap_or(0);
        let stride = usize_of(v, "byteStride").unwrap_or(element);
        // Checked: the numbers come from the file, and a wrapped sum would pass the bound.
        let start = view_offset.checked_add(offset).ok_or_else(too_short)?;
        let needed = match count {
            0 => 0,
            _ => (count - 1)
                .checked_mul(stride)
                .and_then(|n| n.checked_add(element))
                .ok_or_else(too_short)?,
        };
        let end = view_offset.checked_add(length).ok_or_else(too_short)?;
        let fits = matches!(start.checked_add(needed), Some(last) if last <= end);
        if !fits || end > self.bytes.len() {
            return Err(too_short());
        }
        let mut out = Vec::with_capacity(count * element);
        for i in 0..count {
            out.extend_from_slice(&self.bytes[start + i * stride..][..element]);
        }
        Ok(out)
    }

    fn apply_sparse(&self, doc: &Value, sparse: &Value, raw: &mut RawAccessor) -> Result<()> {
        let count = usize_of(sparse, "count").unwrap_or(0);
        let (indices, values) = (&sparse["indices"], &sparse["values"]);
        let index_type = usize_of(indices, "componentType").unwrap_or(0) as u32;
        let index_size = component_size(index_type)
            .ok_or_else(|| anyhow!("sparse indices: unknown componentType"))?;
        let view = |v: &Value| {
            usize_of(v, "bufferView").ok_or_else(|| anyhow!("sparse accessor without bufferView"))
        };
        let offset = |v: &Value| usize_of(v, "byteOffset").unwrap_or(0);
        let at = self.elements(doc, view(indices)?, offset(indices), index_size, count)?;
        let new = self.elements(doc, view(values)?, offset(values), raw.element, count)?;
        for (k, i) in at.chunks_exact(index_size).enumerate() {
            let mut le = [0u8; 4];
            le[..index_size].copy_from_slice(i);
            let i = u32::from_le_bytes(le) as usize;
            let dst = raw
                .bytes
                .get_mut(i * raw.element..(i + 1) * raw.element)
                .ok_or_else(|| anyhow!("sparse index {i} out of range"))?;
            dst.copy_from_slice(&new[k * raw.element..][..raw.element]);
        }
        Ok(())
    }
}

/// One accessor's elements as stored, and its shape.
pub(super) struct RawAccessor {
    pub component_type: u32,
    pub components: usize,
    /// Bytes per element, without stride padding.
    pub element: usize,
    /// "SCALAR", "VEC2", …
    pub kind: String,
    pub normalized: bool,
    /// The input declared min/max (so the rewritten accessor keeps them, recomputed).
    pub has_bounds: bool,
    pub bytes: Vec<u8>,
}

impl RawAccessor {
    pub fn count(&self) -> usize {
        self.bytes.len() / self.element
    }

    /// The elements `vertices` (indices into this accessor), packed.
    pub fn gather(&self, vertices: &[u32]) -> Result<Vec<u8>> {
        let mut out = Vec::with_capacity(vertices.len() * self.element);
        for &v in vertices {
            let e = self
                .bytes
                .get(v as usize * self.element..(v as usize + 1) * self.element)
                .ok_or_else(|| {
                    anyhow!("vertex {v} is out of range for {} elements", self.count())
                })?;
            out.extend_from_slice(e);
        }
        Ok(out)
    }

    /// Per-component min and max of packed `elements`, as stored (glTF's min/max ignore
    /// `normalized`); floats are exact f32 values written as JSON doubles.
    fn bounds(&self, elements: &[u8]) -> (Vec<f64>, Vec<f64>) {
        let size = self.element / self.components;
        let mut min = vec![f64::INFINITY; self.components];
        let mut max = vec![f64::NEG_INFINITY; self.components];
        for e in elements.chunks_exact(self.element) {
            for (k, c) in e.chunks_exact(size).enumerate() {
                let x = component_value(self.component_type, c);
                min[k] = min[k].min(x);
                max[k] = max[k].max(x);
            }
        }
        (min, max)
    }
}

fn component_size(component_type: u32) -> Option<usize> {
    match component_type {
        5120 | 5121 => Some(1),
        5122 | 5123 => Some(2),
        5125 | 5126 => Some(4),
        _ => None,
    }
}

fn component_value(component_type: u32, c: &[u8]) -> f64 {
    match component_type {
        5120 => f64::from(c[0] as i8),
        5121 => f64::from(c[0]),
        5122 => f64::from(i16::from_le_bytes([c[0], c[1]])),
        5123 => f64::from(u16::from_le_bytes([c[0], c[1]])),
        5125 => f64::from(u32::from_le_bytes([c[0], c[1], c[2], c[3]])),
        _ => f64::from(f32::from_le_bytes([c[0], c[1], c[2], c[3]])),
    }
}

fn pad4(bytes: &mut Vec<u8>) {
    bytes.resize(bytes.len().next_multiple_of(4), 0);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn doc_with(bytes: Vec<u8>, accessor: Value, views: Value) -> (Value, Bin) {
        let doc = json!({ "accessors": [accessor], "bufferViews": views });
        (doc, Bin { bytes })
    }

    #[test]
    fn strided_and_sparse_accessors_read_as_packed_elements() {
        // Three u16 VEC2 at stride 8, then sparse: vertex 1 replaced by (7, 8).
        let mut bytes = Vec::new();
        for v in [[1u16, 2], [3, 4], [5, 6]] {
            bytes.extend(v.iter().flat_map(|c| c.to_le_bytes()));
            bytes.extend([0xAA; 4]);
        }
        let sparse_at = bytes.len();
        bytes.extend([1u8, 0, 0, 0]);
        bytes.extend([7u16, 8].iter().flat_map(|c| c.to_le_bytes()));
        let views = json!([
            { "buffer": 0, "byteLength": 24, "byteStride": 8 },
            { "buffer": 0, "byteOffset": sparse_at, "byteLength": 4 },
            { "buffer": 0, "byteOffset": sparse_at + 4, "byteLength": 4 },
        ]);
        let accessor = json!({
            "bufferView": 0, "componentType": 5123, "count": 3, "type": "VEC2", "min": [1, 2], "max": [5, 6],
            "sparse": { "count": 1, "indices": { "bufferView": 1, "componentType": 5125 }, "values": { "bufferView": 2 } }
        });
        let (mut doc, mut bin) = doc_with(bytes, accessor, views);
        let raw = bin.read(&doc, 0).unwrap();
        let values: Vec<u16> = raw
            .bytes
            .chunks_exact(2)
            .map(|c| u16::from_le_bytes([c[0], c[1]]))
            .collect();
        assert_eq!(values, [1, 2, 7, 8, 5, 6]);
        // Gathered (2, 1, 1): 4-byte elements need no stride; bounds recomputed.
        let gathered = raw.gather(&[2, 1, 1]).unwrap();
        let a = bin.push_attribute(&mut doc, &raw, &gathered, raw.has_bounds);
        assert_eq!(doc["accessors"][a]["min"], json!([5.0, 6.0]));
        assert_eq!(doc["accessors"][a]["max"], json!([7.0, 8.0]));
        assert_eq!(doc["accessors"][a]["count"], json!(3));
        assert!(
            raw.gather(&[3]).is_err(),
            "out of range is an error, not a panic"
        );
    }

    /// Offsets, strides and counts near the top of usize are errors, not wrapped sums that
    /// pass the bounds check and then index past the buffer.
    #[test]
    fn sizes_that_overflow_are_errors() {
        let huge = u64::MAX - 2;
        let views = json!([{ "buffer": 0, "byteOffset": huge, "byteLength": 8 }]);
        let accessor =
            json!({ "bufferView": 0, "componentType": 5126, "count": 1, "type": "SCALAR" });
        let (doc, bin) = doc_with(vec![0; 16], accessor, views);
        let err = bin
            .read(&doc, 0)
            .err()
            .expect("an offset past usize is read");
        assert!(format!("{err:#}").contains("too short"), "{err:#}");
        let views = json!([{ "buffer": 0, "byteLength": 16, "byteStride": huge }]);
        let accessor =
            json!({ "bufferView": 0, "componentType": 5126, "count": 3, "type": "SCALAR" });
        let (doc, bin) = doc_with(vec![0; 16], accessor, views);
        assert!(bin.read(&doc, 0).is_err());
        let accessor = json!({ "componentType": 5126, "count": huge, "type": "VEC4" });
        let (doc, bin) = doc_with(vec![0; 16], accessor, json!([]));
        let err = bin.read(&doc, 0).err().expect("a count past usize is read");
        assert!(format!("{err:#}").contains("overflows"), "{err:#}");
    }

    #[test]
    fn three_byte_colours_are_padded_to_a_four_byte_stride() {
        let accessor = json!({ "bufferView": 0, "componentType": 5121, "normalized": true, "count": 2, "type": "VEC3" });
        let views = json!([{ "buffer": 0, "byteLength": 6 }]);
        let (mut doc, mut bin) = doc_with(vec![1, 2, 3, 4, 5, 6, 0, 0], accessor, views);
        let raw = bin.read(&doc, 0).unwrap();
        let a = bin.push_attribute(&mut doc, &raw, &raw.gather(&[1, 0]).unwrap(), false);
        let view =
            &doc["bufferViews"][doc["accessors"][a]["bufferView"].as_u64().unwrap() as usize];
        assert_eq!(view["byteStride"], json!(4));
        let at = view["byteOffset"].as_u64().unwrap() as usize;
        assert_eq!(&bin.bytes[at..at + 8], &[4, 5, 6, 0, 1, 2, 3, 0]);
        assert_eq!(doc["accessors"][a]["normalized"], json!(true));
    }
}
