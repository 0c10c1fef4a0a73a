//! A hand-written ONNX model builder for tests: protobuf bytes with no protobuf dependency.
//!
//! Tests of the ONNX-backed models (SAM2, LoFTR, LaMa) need a model with the real input/output
//! signature so that the real loading, pre- and post-processing code runs. Exported networks are
//! megabytes and cannot be fetched; a graph of a few standard operators that computes something
//! checkable (a mask drawn from the prompt points, shifted keypoints) is written here instead.
//! Only the parts of `onnx.proto` these graphs use are encoded: ModelProto, GraphProto,
//! NodeProto, AttributeProto (int, ints), TensorProto (raw data), ValueInfoProto.

/// ONNX element types used here.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ElemType {
    Float = 1,
    Int64 = 7,
}

/// A node attribute.
#[derive(Clone, Debug)]
pub enum Attr {
    Int(i64),
    Ints(Vec<i64>),
}

/// A graph under construction. Dimensions < 0 in inputs/outputs are written as symbolic.
#[derive(Default)]
pub struct GraphBuilder {
    nodes: Vec<Vec<u8>>,
    initializers: Vec<Vec<u8>>,
    inputs: Vec<Vec<u8>>,
    outputs: Vec<Vec<u8>>,
    counter: usize,
}

fn varint(out: &mut Vec<u8>, mut v: u64) {
    loop {
        let byte = (v & 0x7f) as u8;
        v >>= 7;
        if v == 0 {
            out.push(byte);
            return;
        }
        out.push(byte | 0x80);
    }
}

fn key(out: &mut Vec<u8>, field: u32, wire: u32) {
    varint(out, ((field << 3) | wire) as u64);
}

fn int_field(out: &mut Vec<u8>, field: u32, v: i64) {
    key(out, field, 0);
    varint(out, v as u64);
}

fn bytes_field(out: &mut Vec<u8>, field: u32, bytes: &[u8]) {
    key(out, field, 2);
    varint(out, bytes.len() as u64);
    out.extend_from_slice(bytes);
}

fn value_info(name: &str, elem: ElemType, dims: &[i64]) -> Vec<u8> {
    let mut shape = Vec::new();
    for (i, &d) in dims.iter().enumerate() {
        let mut dim = Vec::new();
        if d >= 0 {
            int_field(&mut dim, 1, d);
        } else {
            bytes_field(&mut dim, 2, format!("d{i}").as_bytes());
        }
        bytes_field(&mut shape, 1, &dim);
    }
    let mut tensor_type = Vec::new();
    int_field(&mut tensor_type, 1, elem as i64);
    bytes_field(&mut tensor_type, 2, &shape);
    let mut type_proto = Vec::new();
    bytes_field(&mut type_proto, 1, &tensor_type);
    let mut vi = Vec::new();
    bytes_field(&mut vi, 1, name.as_bytes());
    bytes_field(&mut vi, 2, &type_proto);
    vi
}

impl GraphBuilder {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn input(&mut self, name: &str, elem: ElemType, dims: &[i64]) -> &mut Self {
        self.inputs.push(value_info(name, elem, dims));
        self
    }

    pub fn output(&mut self, name: &str, elem: ElemType, dims: &[i64]) -> &mut Self {
        self.outputs.push(value_info(name, elem, dims));
        self
    }

    /// A float constant tensor; returns its name.
    pub fn constant_f32(&mut self, dims: &[i64], values: &[f32]) -> String {
        let raw: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        self.constant_raw(dims, ElemType::Float, &raw)
    }

    /// An int64 constant tensor (shapes, axes, repeats); returns its name.
    pub fn constant_i64(&mut self, dims: &[i64], values: &[i64]) -> String {
        let raw: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        self.constant_raw(dims, ElemType::Int64, &raw)
    }

    fn constant_raw(&mut self, dims: &[i64], elem: ElemType, raw: &[u8]) -> String {
        let name = self.fresh("const");
        let mut t = Vec::new();
        for &d in dims {
            int_field(&mut t, 1, d);
        }
        int_field(&mut t, 2, elem as i64);
        bytes_field(&mut t, 8, name.as_bytes());
        bytes_field(&mut t, 9, raw);
        self.initializers.push(t);
        name
    }

    fn fresh(&mut self, prefix: &str) -> String {
        self.counter += 1;
        format!("{prefix}_{}", self.counter)
    }

    /// Adds `op(inputs) -> output` and returns the output's name (`output` or a fresh one).
    pub fn node(
        &mut self,
        op: &str,
        inputs: &[&str],
        output: Option<&str>,
        attrs: &[(&str, Attr)],
    ) -> String {
        let out = output.map_or_else(|| self.fresh(op), str::to_string);
        let mut n = Vec::new();
        for i in inputs {
            bytes_field(&mut n, 1, i.as_bytes());
        }
        bytes_field(&mut n, 2, out.as_bytes());
        let node_name = self.fresh("node");
        bytes_field(&mut n, 3, node_name.as_bytes());
        bytes_field(&mut n, 4, op.as_bytes());
        for (name, attr) in attrs {
            let mut a = Vec::new();
            bytes_field(&mut a, 1, name.as_bytes());
            match attr {
                Attr::Int(i) => {
                    int_field(&mut a, 3, *i);
                    int_field(&mut a, 20, 2);
                }
                Attr::Ints(v) => {
                    for i in v {
                        int_field(&mut a, 8, *i);
                    }
                    int_field(&mut a, 20, 7);
                }
            }
            bytes_field(&mut n, 5, &a);
        }
        self.nodes.push(n);
        out
    }

    /// Serialises the model (IR version 8, default opset 17).
    pub fn build(&self) -> Vec<u8> {
        let mut g = Vec::new();
        for n in &self.nodes {
            bytes_field(&mut g, 1, n);
        }
        bytes_field(&mut g, 2, b"homer_test_graph");
        for t in &self.initializers {
            bytes_field(&mut g, 5, t);
        }
        for i in &self.inputs {
            bytes_field(&mut g, 11, i);
        }
        for o in &self.outputs {
            bytes_field(&mut g, 12, o);
        }
        let mut m = Vec::new();
        int_field(&mut m, 1, 8);
        bytes_field(&mut m, 2, b"homer-onnx-testing");
        bytes_field(&mut m, 7, &g);
        let mut opset = Vec::new();
        bytes_field(&mut opset, 1, b"");
        int_field(&mut opset, 2, 17);
        bytes_field(&mut m, 8, &opset);
        m
    }
}

/// A stand-in SAM2 image encoder with the export's signature: `image` [1,3,1024,1024] →
/// `image_embed` [1,256,64,64], `high_res_feats_0` [1,32,256,256], `high_res_feats_1`
/// [1,64,128,128], each the channel mean of the input, average-pooled to its size and repeated.
pub fn sam2_encoder() -> Vec<u8> {
    let mut g = GraphBuilder::new();
    g.input("image", ElemType::Float, &[1, 3, 1024, 1024]);
    let mean = g.node(
        "ReduceMean",
        &["image"],
        None,
        &[("axes", Attr::Ints(vec![1])), ("keepdims", Attr::Int(1))],
    );
    for (name, stride, channels) in [
        ("image_embed", 16, 256),
        ("high_res_feats_0", 4, 32),
        ("high_res_feats_1", 8, 64),
    ] {
        let pooled = g.node(
            "AveragePool",
            &[&mean],
            None,
            &[
                ("kernel_shape", Attr::Ints(vec![stride, stride])),
                ("strides", Attr::Ints(vec![stride, stride])),
            ],
        );
        let repeats = g.constant_i64(&[4], &[1, channels, 1, 1]);
        g.node("Tile", &[&pooled, &repeats], Some(name), &[]);
        let side = 1024 / stride;
        g.output(name, ElemType::Float, &[1, channels, side, side]);
    }
    g.build()
}

/// Radii (in the 1024 frame) of the three masks of [`sam2_decoder`]; the middle one scores best.
pub const SAM2_TEST_RADII: [f32; 3] = [40.0, 96.0, 160.0];

/// A stand-in SAM2 prompt decoder with the export's signature. Its mask logits are
/// `r² − ‖g − p₀‖²` on the 256×256 low-resolution grid (cell centres `g` in the 1024 frame) for
/// `p₀` the first prompt point and the radii [`SAM2_TEST_RADII`] — disks around the first point,
/// so a test can check every coordinate transform; `iou_predictions` favours the middle disk.
/// The embeddings are added with weight 0 so that the graph consumes them.
pub fn sam2_decoder() -> Vec<u8> {
    let mut g = GraphBuilder::new();
    g.input("image_embed", ElemType::Float, &[1, 256, 64, 64]);
    g.input("high_res_feats_0", ElemType::Float, &[1, 32, 256, 256]);
    g.input("high_res_feats_1", ElemType::Float, &[1, 64, 128, 128]);
    g.input("point_coords", ElemType::Float, &[1, -1, 2]);
    g.input("point_labels", ElemType::Float, &[1, -1]);
    g.input("mask_input", ElemType::Float, &[1, 1, 256, 256]);
    g.input("has_mask_input", ElemType::Float, &[1]);
    let centres: Vec<f32> = (0..256).map(|i| (i as f32 + 0.5) * 4.0).collect();
    let gx = g.constant_f32(&[1, 1, 1, 256], &centres);
    let gy = g.constant_f32(&[1, 1, 256, 1], &centres);
    let (s0, s1, e1, e2) = (
        g.constant_i64(&[3], &[0, 0, 0]),
        g.constant_i64(&[3], &[1, 1, 1]),
        g.constant_i64(&[3], &[1, 1, 2]),
        g.constant_i64(&[3], &[0, 0, 1]),
    );
    let px = g.node("Slice", &["point_coords", &s0, &s1], None, &[]);
    let py = g.node("Slice", &["point_coords", &e2, &e1], None, &[]);
    let shape = g.constant_i64(&[4], &[1, 1, 1, 1]);
    let px = g.node("Reshape", &[&px, &shape], None, &[]);
    let py = g.node("Reshape", &[&py, &shape], None, &[]);
    let dx = g.node("Sub", &[&gx, &px], None, &[]);
    let dy = g.node("Sub", &[&gy, &py], None, &[]);
    let dx2 = g.node("Mul", &[&dx, &dx], None, &[]);
    let dy2 = g.node("Mul", &[&dy, &dy], None, &[]);
    let d2 = g.node("Add", &[&dx2, &dy2], None, &[]);
    let zero = g.constant_f32(&[], &[0.0]);
    let embed_sum = g.node(
        "ReduceSum",
        &["image_embed"],
        None,
        &[("keepdims", Attr::Int(0))],
    );
    let unused = g.node("Mul", &[&embed_sum, &zero], None, &[]);
    let d2 = g.node("Add", &[&d2, &unused], None, &[]);
    let mut masks = Vec::new();
    for r in SAM2_TEST_RADII {
        let r2 = g.constant_f32(&[], &[r * r]);
        masks.push(g.node("Sub", &[&r2, &d2], None, &[]));
    }
    let refs: Vec<&str> = masks.iter().map(String::as_str).collect();
    g.node("Concat", &refs, Some("masks"), &[("axis", Attr::Int(1))]);
    let iou = g.constant_f32(&[1, 3], &[0.3, 0.9, 0.5]);
    g.node("Identity", &[&iou], Some("iou_predictions"), &[]);
    g.output("masks", ElemType::Float, &[1, 3, 256, 256]);
    g.output("iou_predictions", ElemType::Float, &[1, 3]);
    g.build()
}

/// The keypoints of [`loftr`] in the 640×480 frame, with their confidences.
pub const LOFTR_TEST_POINTS: [([f32; 2], f32); 5] = [
    ([100.0, 100.0], 0.9),
    ([500.0, 120.0], 0.8),
    ([320.0, 240.0], 0.1),
    ([150.0, 400.0], 0.95),
    ([600.0, 420.0], 0.5),
];
/// The shift of [`loftr`]'s `keypoints1` relative to `keypoints0`, in the 640×480 frame.
pub const LOFTR_TEST_SHIFT: [f32; 2] = [12.0, -6.0];

/// A stand-in LoFTR with the export's signature: `image0`, `image1` [1,1,480,640] →
/// `keypoints0` [N,2] (fixed points), `keypoints1` = `keypoints0` + [`LOFTR_TEST_SHIFT`],
/// `confidence` [N] (one below the default threshold), plus 0 × the images' mean.
pub fn loftr() -> Vec<u8> {
    let mut g = GraphBuilder::new();
    g.input("image0", ElemType::Float, &[1, 1, 480, 640]);
    g.input("image1", ElemType::Float, &[1, 1, 480, 640]);
    let n = LOFTR_TEST_POINTS.len() as i64;
    let pts: Vec<f32> = LOFTR_TEST_POINTS.iter().flat_map(|(p, _)| *p).collect();
    let conf: Vec<f32> = LOFTR_TEST_POINTS.iter().map(|(_, c)| *c).collect();
    let k0 = g.constant_f32(&[n, 2], &pts);
    let shift = g.constant_f32(&[1, 2], &LOFTR_TEST_SHIFT);
    let zero = g.constant_f32(&[], &[0.0]);
    let m0 = g.node(
        "ReduceMean",
        &["image0"],
        None,
        &[("keepdims", Attr::Int(0))],
    );
    let m1 = g.node(
        "ReduceMean",
        &["image1"],
        None,
        &[("keepdims", Attr::Int(0))],
    );
    let m = g.node("Add", &[&m0, &m1], None, &[]);
    let z = g.node("Mul", &[&m, &zero], None, &[]);
    g.node("Add", &[&k0, &z], Some("keypoints0"), &[]);
    let k1 = g.node("Add", &[&k0, &shift], None, &[]);
    g.node("Add", &[&k1, &z], Some("keypoints1"), &[]);
    let c = g.constant_f32(&[n], &conf);
    g.node("Add", &[&c, &z], Some("confidence"), &[]);
    g.output("keypoints0", ElemType::Float, &[-1, 2]);
    g.output("keypoints1", ElemType::Float, &[-1, 2]);
    g.output("confidence", ElemType::Float, &[-1]);
    g.build()
}

/// Writes `bytes` to `dir/name` and returns the path (tests keep models in a temp dir).
pub fn write_model(
    dir: &std::path::Path,
    name: &str,
    bytes: &[u8],
) -> std::io::Result<std::path::PathBuf> {
    let p = dir.join(name);
    std::fs::write(&p, bytes)?;
    Ok(p)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn varints_encode_like_protobuf() {
        let mut v = Vec::new();
        varint(&mut v, 300);
        assert_eq!(v, [0xac, 0x02]);
        let mut v = Vec::new();
        varint(&mut v, (-1i64) as u64);
        assert_eq!(v.len(), 10);
    }

    #[test]
    fn tiny_model_runs_in_onnx_runtime() {
        if !crate::models::onnx::runtime_available() {
            eprintln!("skipped: no ONNX Runtime library (scripts/fetch_onnxruntime.sh)");
            return;
        }
        let mut g = GraphBuilder::new();
        g.input("x", ElemType::Float, &[1, 3]);
        let two = g.constant_f32(&[1], &[2.0]);
        g.node("Mul", &["x", &two], Some("y"), &[]);
        g.output("y", ElemType::Float, &[1, 3]);
        let dir = tempfile::tempdir().unwrap();
        let path = write_model(dir.path(), "double.onnx", &g.build()).unwrap();
        let model = crate::models::onnx::OnnxModel::open(&path, &Default::default()).unwrap();
        model.expect_signature(&["x"], &["y"]).unwrap();
        let mut s = model.session.lock().unwrap();
        let x = ort::value::Tensor::from_array(([1usize, 3], vec![1.0f32, -2.0, 0.5])).unwrap();
        let out = s.run(ort::inputs!["x" => x]).unwrap();
        let (_, y) = out["y"].try_extract_tensor::<f32>().unwrap();
        assert_eq!(y, &[2.0, -4.0, 1.0]);
    }
}
