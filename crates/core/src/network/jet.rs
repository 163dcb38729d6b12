//! Second-order forward-mode derivatives in two variables: a value carried with its
//! gradient and Hessian with respect to the material coordinates (s, t). The network's
//! physics losses need second derivatives of its output; jets give them exactly, layer
//! by layer, and their adjoints give the parameter gradients.

/// f with ∂f/∂s, ∂f/∂t, ∂²f/∂s², ∂²f/∂t², ∂²f/∂s∂t.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Jet {
    /// f
    pub v: f64,
    /// ∂f/∂s
    pub s: f64,
    /// ∂f/∂t
    pub t: f64,
    /// ∂²f/∂s²
    pub ss: f64,
    /// ∂²f/∂t²
    pub tt: f64,
    /// ∂²f/∂s∂t
    pub st: f64,
}

impl Jet {
    /// A constant.
    pub fn constant(v: f64) -> Self {
        Jet { v, ..Default::default() }
    }

    /// self += k·o
    #[inline]
    pub fn add_scaled(&mut self, k: f64, o: &Jet) {
        self.v += k * o.v;
        self.s += k * o.s;
        self.t += k * o.t;
        self.ss += k * o.ss;
        self.tt += k * o.tt;
        self.st += k * o.st;
    }

    /// k·self
    pub fn scaled(&self, k: f64) -> Jet {
        Jet { v: k * self.v, s: k * self.s, t: k * self.t, ss: k * self.ss, tt: k * self.tt, st: k * self.st }
    }

    /// Σ component-wise products (the adjoint pairing of two jets).
    #[inline]
    pub fn dot(&self, o: &Jet) -> f64 {
        self.v * o.v + self.s * o.s + self.t * o.t + self.ss * o.ss + self.tt * o.tt + self.st * o.st
    }

    /// The product g·o by Leibniz's rule.
    pub fn mul(g: &Jet, o: &Jet) -> Jet {
        Jet {
            v: g.v * o.v,
            s: g.s * o.v + g.v * o.s,
            t: g.t * o.v + g.v * o.t,
            ss: g.ss * o.v + 2.0 * g.s * o.s + g.v * o.ss,
            tt: g.tt * o.v + 2.0 * g.t * o.t + g.v * o.tt,
            st: g.st * o.v + g.s * o.t + g.t * o.s + g.v * o.st,
        }
    }

    /// Adjoint of [`Jet::mul`] with respect to `o` (g held fixed).
    pub fn mul_adjoint(g: &Jet, gp: &Jet) -> Jet {
        Jet {
            v: gp.v * g.v + gp.s * g.s + gp.t * g.t + gp.ss * g.ss + gp.tt * g.tt + gp.st * g.st,
            s: gp.s * g.v + 2.0 * gp.ss * g.s + gp.st * g.t,
            t: gp.t * g.v + 2.0 * gp.tt * g.t + gp.st * g.s,
            ss: gp.ss * g.v,
            tt: gp.tt * g.v,
            st: gp.st * g.v,
        }
    }

    /// tanh(a) with its derivatives, and the (T, T', T'', T''') needed by the adjoint.
    pub fn tanh(a: &Jet) -> (Jet, [f64; 4]) {
        let t0 = a.v.tanh();
        let t1 = 1.0 - t0 * t0;
        let t2 = -2.0 * t0 * t1;
        let t3 = -2.0 * (t1 * t1 + t0 * t2);
        let j = Jet {
            v: t0,
            s: t1 * a.s,
            t: t1 * a.t,
            ss: t2 * a.s * a.s + t1 * a.ss,
            tt: t2 * a.t * a.t + t1 * a.tt,
            st: t2 * a.s * a.t + t1 * a.st,
        };
        (j, [t0, t1, t2, t3])
    }

    /// Adjoint of [`Jet::tanh`]: from dL/dh to dL/da.
    pub fn tanh_adjoint(a: &Jet, d: [f64; 4], gh: &Jet) -> Jet {
        let [_, t1, t2, t3] = d;
        Jet {
            v: gh.v * t1
                + gh.s * t2 * a.s
                + gh.t * t2 * a.t
                + gh.ss * (t3 * a.s * a.s + t2 * a.ss)
                + gh.tt * (t3 * a.t * a.t + t2 * a.tt)
                + gh.st * (t3 * a.s * a.t + t2 * a.st),
            s: gh.s * t1 + gh.ss * 2.0 * t2 * a.s + gh.st * t2 * a.t,
            t: gh.t * t1 + gh.tt * 2.0 * t2 * a.t + gh.st * t2 * a.s,
            ss: gh.ss * t1,
            tt: gh.tt * t1,
            st: gh.st * t1,
        }
    }
}
