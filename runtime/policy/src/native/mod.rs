//! The policy network computed by hand: the same arithmetic as the exported graph, in the layout and order
//! that suit one decision on one core.
//!
//! Why: tract runs the shipped network in ~2.6 ms on this project's machine (its 2 × 2 pools of stride 2
//! take a scalar loop, its convolutions pack their input per call); issue 18 asks for 1 ms. Here the first
//! convolution runs directly, the other four as Winograd F(2 × 2, 3 × 3) with the pools folded in
//! ([`conv`]), over one small matrix kernel with the weights packed at load ([`gemm`]). The weights come out
//! of the ONNX file ([`read`]) only when its graph is exactly the network of
//! `models/lookaround_models/policy_net.py`; anything else runs on tract. [`crate::OnnxPolicy`] checks
//! this network against tract on probe inputs at every load and keeps tract if they differ.
//!
//! Not for: other architectures, batches, training. Thread-safety: a [`Network`] owns its scratch; one
//! thread runs it at a time (`&mut self`).

pub mod conv;
pub mod gemm;
pub mod read;

use conv::{ConvWeights, DirectPooled, Winograd, max_pool2, winograd_scratch};
use gemm::mul_add;

/// A linear layer `y = W x + b`, `W` row-major `rows × cols` (torch's `[out, in]`).
#[derive(Debug, Clone)]
pub struct Linear {
    pub rows: usize,
    pub cols: usize,
    pub weight: Vec<f32>,
    pub bias: Vec<f32>,
}

/// Everything the network computes the goal from, as read from the file.
#[derive(Debug, Clone)]
pub struct Weights {
    /// The five 3 × 3 convolutions, in order.
    pub convs: [ConvWeights; 5],
    /// The orientation embedding, `bins × width` row-major.
    pub embedding: Vec<f32>,
    pub embedding_width: usize,
    /// The trunk's two linear layers (each followed by ReLU) and the actor's mean.
    pub trunk: [Linear; 2],
    pub mean: Linear,
    /// `mean_bound` of `mean_bound · tanh(raw / mean_bound)`.
    pub mean_bound: f32,
    /// The exported `goal_logit_std`, a constant of the file.
    pub logit_std: Option<[f32; 2]>,
}

/// Which instructions the arithmetic runs with, chosen once per machine.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Isa {
    /// x86-64 with AVX2 and FMA: 8 lanes, fused multiply-adds.
    Avx2Fma,
    /// Whatever the build's baseline target gives (SSE2 on x86-64, NEON on aarch64).
    Baseline,
}

impl Isa {
    /// The best this machine has.
    pub fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
            return Isa::Avx2Fma;
        }
        Isa::Baseline
    }

    pub fn name(self) -> &'static str {
        match self {
            Isa::Avx2Fma => "AVX2+FMA",
            Isa::Baseline => "baseline SIMD",
        }
    }
}

/// Buffers of one run, sized at construction.
#[derive(Debug)]
struct Scratch {
    /// Ping-pong activations, large enough for any layer's output.
    a: Vec<f32>,
    b: Vec<f32>,
    /// The first convolution's padded input and rows.
    direct: Vec<f32>,
    /// Winograd's transformed input and products.
    v: Vec<f32>,
    m: Vec<f32>,
    /// Winograd's row buffers.
    rows: Vec<f32>,
    /// The trunk's input: flattened encoder output then the embedding.
    features: Vec<f32>,
    hidden: [Vec<f32>; 2],
}

/// The network, ready to run.
#[derive(Debug)]
pub struct Network {
    k: usize,
    isa: Isa,
    pool_input: usize,
    conv1: DirectPooled,
    /// The other four convolutions.
    convs: [Winograd; 4],
    embedding: Vec<f32>,
    embedding_width: usize,
    trunk: [Linear; 2],
    mean: Linear,
    mean_bound: f32,
    logit_std: Option<[f32; 2]>,
    scratch: Scratch,
}

impl Network {
    /// The network for maps of side `k`, or what does not fit: the channels must chain (2 in, each
    /// convolution's output the next one's input, the trunk's input the flattened encoder plus the
    /// embedding), `k` a multiple of 16, the Winograd layers' output channels multiples of
    /// [`gemm::MR`].
    pub fn new(w: Weights, k: usize, isa: Isa) -> Result<Self, String> {
        if k == 0 || !k.is_multiple_of(16) {
            return Err(format!("map side {k} is not a positive multiple of 16"));
        }
        let Weights {
            convs,
            embedding,
            embedding_width,
            trunk,
            mean,
            mean_bound,
            logit_std,
        } = w;
        let mut cin = 2;
        for (i, c) in convs.iter().enumerate() {
            if c.cin != cin || c.weight.len() != c.cout * c.cin * 9 || c.bias.len() != c.cout {
                return Err(format!(
                    "convolution {i} is {}→{} with {} weights, expected {cin} input channels",
                    c.cin,
                    c.cout,
                    c.weight.len()
                ));
            }
            if i > 0 && c.cout % gemm::MR != 0 {
                return Err(format!(
                    "convolution {i} has {} outputs, not a multiple of {}",
                    c.cout,
                    gemm::MR
                ));
            }
            cin = c.cout;
        }
        let side = k / 16;
        let flat = cin * side * side;
        if embedding_width == 0 || embedding.len() != crate::ORIENTATION_BINS * embedding_width {
            return Err(format!(
                "embedding of {} values is not {} bins × {embedding_width}",
                embedding.len(),
                crate::ORIENTATION_BINS
            ));
        }
        let chain = [
            ("trunk.0", &trunk[0], flat + embedding_width),
            ("trunk.1", &trunk[1], trunk[0].rows),
            ("mean", &mean, trunk[1].rows),
        ];
        for (name, l, cols) in chain {
            if l.cols != cols || l.weight.len() != l.rows * l.cols || l.bias.len() != l.rows {
                return Err(format!("{name} is {}×{}, expected {cols} inputs", l.rows, l.cols));
            }
        }
        if mean.rows != 2 || !(mean_bound.is_finite() && mean_bound > 0.0) {
            return Err(format!(
                "the goal head has {} outputs and bound {mean_bound}",
                mean.rows
            ));
        }
        // Sides: the input pool halves k; convolutions 1-3 pool after themselves.
        let sides = [k / 2, k / 4, k / 8, k / 16, k / 16];
        let pooled = [true, true, true, false, false];
        let mut largest = 2 * (k / 2) * (k / 2);
        let (mut v_len, mut m_len) = (0, 0);
        for (i, c) in convs.iter().enumerate() {
            let out_side = if pooled[i] { sides[i] / 2 } else { sides[i] };
            largest = largest.max(c.cout * out_side * out_side);
            if i > 0 {
                let (v, m) = winograd_scratch(c.cin, c.cout, sides[i], sides[i]);
                (v_len, m_len) = (v_len.max(v), m_len.max(m));
            }
        }
        let [c1, c2, c3, c4, c5] = convs;
        let c1_cout = c1.cout;
        let conv1 = DirectPooled::new(c1);
        if !conv1.fits(sides[0], sides[0]) {
            return Err(format!(
                "the first convolution has {} outputs on a {} wide input: expected an even count and a width \
                 that is a multiple of {}",
                c1_cout,
                sides[0],
                conv::DIRECT_COLUMNS
            ));
        }
        let direct = conv1.scratch_len(sides[0], sides[0]);
        let convs = [c2, c3, c4, c5].map(|c| Winograd::new(&c));
        let scratch = Scratch {
            a: vec![0.0; largest],
            b: vec![0.0; largest],
            direct: vec![0.0; direct],
            v: vec![0.0; v_len],
            m: vec![0.0; m_len],
            rows: vec![0.0; 6 * sides[1] + 2],
            features: vec![0.0; flat + embedding_width],
            hidden: [vec![0.0; trunk[0].rows], vec![0.0; trunk[1].rows]],
        };
        Ok(Self {
            k,
            isa,
            pool_input: 2,
            conv1,
            convs,
            embedding,
            embedding_width,
            trunk,
            mean,
            mean_bound,
            logit_std,
            scratch,
        })
    }

    pub fn isa(&self) -> Isa {
        self.isa
    }

    pub fn logit_std(&self) -> Option<[f32; 2]> {
        self.logit_std
    }

    /// The goal `sigmoid(mean)` for `maps` (`[H, M]`, 2 × K × K, channel-major) and an orientation bin
    /// below [`crate::ORIENTATION_BINS`].
    pub fn goal(&mut self, maps: &[f32], bin: usize) -> [f32; 2] {
        assert_eq!(maps.len(), 2 * self.k * self.k, "maps of 2 × K × K");
        assert!(bin < crate::ORIENTATION_BINS, "orientation bin {bin}");
        match self.isa {
            #[cfg(target_arch = "x86_64")]
            #[allow(
                unsafe_code,
                reason = "the crate's one unsafe: calling code compiled for AVX2 and FMA"
            )]
            // SAFETY: Avx2Fma is only chosen when the CPU reports both features (Isa::detect).
            Isa::Avx2Fma => unsafe { self.goal_avx2(maps, bin) },
            _ => self.goal_with::<false>(maps, bin),
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn goal_avx2(&mut self, maps: &[f32], bin: usize) -> [f32; 2] {
        self.goal_with::<true>(maps, bin)
    }

    #[inline(always)]
    fn goal_with<const FMA: bool>(&mut self, maps: &[f32], bin: usize) -> [f32; 2] {
        // The paper's K gets its own copy of the encoder, with every loop's length known.
        if self.k == 128 {
            self.encode::<FMA>(maps, 128);
        } else {
            self.encode::<FMA>(maps, self.k);
        }
        self.head::<FMA>(bin)
    }

    /// The encoder into `scratch.features`' first part (`scratch.b` holds its output).
    #[inline(always)]
    fn encode<const FMA: bool>(&mut self, maps: &[f32], k: usize) {
        let s = &mut self.scratch;
        let (a, b) = (&mut s.a, &mut s.b);
        let (v, m, rows) = (&mut s.v, &mut s.m, &mut s.rows);
        max_pool2(maps, self.pool_input, k, k, a);
        self.conv1.run::<FMA>(a, k / 2, k / 2, &mut s.direct, b);
        let [c2, c3, c4, c5] = &self.convs;
        c2.run::<FMA>(b, k / 4, k / 4, v, m, rows, a, true);
        c3.run::<FMA>(a, k / 8, k / 8, v, m, rows, b, true);
        c4.run::<FMA>(b, k / 16, k / 16, v, m, rows, a, false);
        c5.run::<FMA>(a, k / 16, k / 16, v, m, rows, b, false);
        let flat = s.features.len() - self.embedding_width;
        s.features[..flat].copy_from_slice(&b[..flat]);
    }

    /// The orientation's embedding, the trunk and the goal.
    #[inline(always)]
    fn head<const FMA: bool>(&mut self, bin: usize) -> [f32; 2] {
        let s = &mut self.scratch;
        let flat = s.features.len() - self.embedding_width;
        s.features[flat..]
            .copy_from_slice(&self.embedding[bin * self.embedding_width..][..self.embedding_width]);
        let [h1, h2] = &mut s.hidden;
        linear::<FMA>(&self.trunk[0], &s.features, h1, true);
        linear::<FMA>(&self.trunk[1], h1, h2, true);
        let mut raw = [0.0f32; 2];
        linear::<FMA>(&self.mean, h2, &mut raw, false);
        let bound = f64::from(self.mean_bound);
        raw.map(|r| {
            let mean = bound * (f64::from(r) / bound).tanh();
            (1.0 / (1.0 + (-mean).exp())) as f32
        })
    }
}

/// `y = W x + b`, then ReLU if `relu`: four rows at a time (so four independent sums of 16 lanes hide the
/// multiply-add's latency and share each load of `x`), each summed pairwise at the end.
#[inline(always)]
fn linear<const FMA: bool>(l: &Linear, x: &[f32], y: &mut [f32], relu: bool) {
    const LANES: usize = 16;
    const ROWS: usize = 4;
    let cols = l.cols;
    let x = &x[..cols];
    let body = cols - cols % LANES;
    let finish = |acc: &mut [f32; LANES], tail: f32, bias: f32| {
        let mut width = LANES;
        while width > 1 {
            width /= 2;
            for j in 0..width {
                acc[j] += acc[j + width];
            }
        }
        let v = acc[0] + tail + bias;
        if relu { v.max(0.0) } else { v }
    };
    let mut r = 0;
    while r + ROWS <= l.rows {
        let w: [&[f32]; ROWS] = std::array::from_fn(|i| &l.weight[(r + i) * cols..][..cols]);
        let mut acc = [[0.0f32; LANES]; ROWS];
        for c in (0..body).step_by(LANES) {
            let xc: &[f32; LANES] = x[c..c + LANES].try_into().expect("LANES columns");
            for (acc, w) in acc.iter_mut().zip(&w) {
                let wc: &[f32; LANES] = w[c..c + LANES].try_into().expect("LANES columns");
                for j in 0..LANES {
                    acc[j] = mul_add::<FMA>(wc[j], xc[j], acc[j]);
                }
            }
        }
        for (i, acc) in acc.iter_mut().enumerate() {
            let mut tail = 0.0f32;
            for c in body..cols {
                tail = mul_add::<FMA>(w[i][c], x[c], tail);
            }
            y[r + i] = finish(acc, tail, l.bias[r + i]);
        }
        r += ROWS;
    }
    for (r, (w, out)) in l.weight.chunks_exact(cols).zip(y.iter_mut()).enumerate().skip(r) {
        let mut acc = [0.0f32; LANES];
        for c in (0..body).step_by(LANES) {
            for j in 0..LANES {
                acc[j] = mul_add::<FMA>(w[c + j], x[c + j], acc[j]);
            }
        }
        let mut tail = 0.0f32;
        for c in body..cols {
            tail = mul_add::<FMA>(w[c], x[c], tail);
        }
        *out = finish(&mut acc, tail, l.bias[r]);
    }
}
