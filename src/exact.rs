//! Closed-form reference solutions the shipped cases are validated against.

/// The exact solution of the 1D Riemann problem for an ideal gas (Toro, ch. 4), used for
/// the Sod shock tube.
#[derive(Clone, Copy, Debug)]
pub struct Riemann {
    /// Left state (ρ, u, p).
    pub left: (f64, f64, f64),
    /// Right state (ρ, u, p).
    pub right: (f64, f64, f64),
    /// γ.
    pub gamma: f64,
    /// Star-region pressure p*.
    pub p_star: f64,
    /// Star-region velocity u*.
    pub u_star: f64,
}

impl Riemann {
    /// Solves for the star state by Newton iteration on the pressure function.
    pub fn new(left: (f64, f64, f64), right: (f64, f64, f64), gamma: f64) -> Self {
        let g = gamma;
        let f = |p: f64, (rho, _u, pk): (f64, f64, f64)| -> (f64, f64) {
            let c = (g * pk / rho).sqrt();
            if p > pk {
                let a = 2.0 / ((g + 1.0) * rho);
                let b = (g - 1.0) / (g + 1.0) * pk;
                let s = (a / (p + b)).sqrt();
                ((p - pk) * s, s * (1.0 - 0.5 * (p - pk) / (b + p)))
            } else {
                let e = (g - 1.0) / (2.0 * g);
                (
                    2.0 * c / (g - 1.0) * ((p / pk).powf(e) - 1.0),
                    1.0 / (rho * c) * (p / pk).powf(-(g + 1.0) / (2.0 * g)),
                )
            }
        };
        let du = right.1 - left.1;
        let mut p = 0.5 * (left.2 + right.2);
        for _ in 0..100 {
            let (fl, dl) = f(p, left);
            let (fr, dr) = f(p, right);
            let r = fl + fr + du;
            let dp = r / (dl + dr);
            p = (p - dp).max(1e-12);
            if dp.abs() < 1e-15 * p {
                break;
            }
        }
        let (fl, _) = f(p, left);
        let (fr, _) = f(p, right);
        let u = 0.5 * (left.1 + right.1) + 0.5 * (fr - fl);
        Riemann {
            left,
            right,
            gamma,
            p_star: p,
            u_star: u,
        }
    }

    /// (ρ, u, p) at x/t = s (discontinuity initially at x = 0).
    pub fn sample(&self, s: f64) -> (f64, f64, f64) {
        let g = self.gamma;
        let (ps, us) = (self.p_star, self.u_star);
        if s <= us {
            let (rl, ul, pl) = self.left;
            let cl = (g * pl / rl).sqrt();
            if ps > pl {
                let sl = ul - cl * ((g + 1.0) / (2.0 * g) * ps / pl + (g - 1.0) / (2.0 * g)).sqrt();
                if s < sl {
                    self.left
                } else {
                    let r = rl
                        * ((ps / pl + (g - 1.0) / (g + 1.0))
                            / ((g - 1.0) / (g + 1.0) * ps / pl + 1.0));
                    (r, us, ps)
                }
            } else {
                let shl = ul - cl;
                let cs = cl * (ps / pl).powf((g - 1.0) / (2.0 * g));
                let stl = us - cs;
                if s < shl {
                    self.left
                } else if s > stl {
                    (rl * (ps / pl).powf(1.0 / g), us, ps)
                } else {
                    let c = 2.0 / (g + 1.0) * (cl + (g - 1.0) / 2.0 * (ul - s));
                    let u = 2.0 / (g + 1.0) * (cl + (g - 1.0) / 2.0 * ul + s);
                    let r = rl * (c / cl).powf(2.0 / (g - 1.0));
                    (r, u, pl * (c / cl).powf(2.0 * g / (g - 1.0)))
                }
            }
        } else {
            let (rr, ur, pr) = self.right;
            let cr = (g * pr / rr).sqrt();
            if ps > pr {
                let sr = ur + cr * ((g + 1.0) / (2.0 * g) * ps / pr + (g - 1.0) / (2.0 * g)).sqrt();
                if s > sr {
                    self.right
                } else {
                    let r = rr
                        * ((ps / pr + (g - 1.0) / (g + 1.0))
                            / ((g - 1.0) / (g + 1.0) * ps / pr + 1.0));
                    (r, us, ps)
                }
            } else {
                let shr = ur + cr;
                let cs = cr * (ps / pr).powf((g - 1.0) / (2.0 * g));
                let str_ = us + cs;
                if s > shr {
                    self.right
                } else if s < str_ {
                    (rr * (ps / pr).powf(1.0 / g), us, ps)
                } else {
                    let c = 2.0 / (g + 1.0) * (cr - (g - 1.0) / 2.0 * (ur - s));
                    let u = 2.0 / (g + 1.0) * (-cr + (g - 1.0) / 2.0 * ur + s);
                    let r = rr * (c / cr).powf(2.0 / (g - 1.0));
                    (r, u, pr * (c / cr).powf(2.0 * g / (g - 1.0)))
                }
            }
        }
    }
}

/// Sedov–Taylor constant ξ₀ for γ = 1.4 (docs/method.md §9): 1.00402 in 2D, 1.03278 in 3D.
pub fn sedov_xi0(dim: usize) -> f64 {
    match dim {
        2 => 1.00402,
        3 => 1.03278,
        _ => f64::NAN,
    }
}

/// Sedov–Taylor shock radius R = ξ₀ (E t² / ρ)^{1/(D+2)}.
pub fn sedov_radius(dim: usize, energy: f64, rho: f64, t: f64) -> f64 {
    sedov_xi0(dim) * (energy * t * t / rho).powf(1.0 / (dim as f64 + 2.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sod_star_state_matches_the_reference_values() {
        let r = Riemann::new((1.0, 0.0, 1.0), (0.125, 0.0, 0.1), 1.4);
        assert!((r.p_star - 0.30313).abs() < 1e-5, "{}", r.p_star);
        assert!((r.u_star - 0.92745).abs() < 1e-5, "{}", r.u_star);
        assert_eq!(r.sample(-10.0), (1.0, 0.0, 1.0));
        assert_eq!(r.sample(10.0), (0.125, 0.0, 0.1));
    }
}
