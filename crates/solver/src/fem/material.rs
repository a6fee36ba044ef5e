//! Materials: Lamé parameters from Young's modulus and Poisson's ratio, the names of the
//! hyperelastic models, and [`Material`], one of the models' energies chosen at run time
//! (its energy density, stress and tangent are in [`super::energy`]).
//!
//! For an isotropic linear-elastic solid with Young's modulus `E` and Poisson's ratio
//! `nu`, the Lamé parameters are
//!
//! ```text
//! mu     = E / (2 (1 + nu))                 (shear modulus)
//! lambda = E nu / ((1 + nu) (1 - 2 nu))
//! ```
//!
//! The strain energy is positive definite exactly when `mu > 0` and the bulk modulus
//! `lambda + 2 mu / 3 > 0`, i.e. `E > 0` and `-1 < nu < 1/2`. As `nu -> 1/2` the material
//! becomes incompressible and `lambda` diverges (linear tetrahedra then lock).

use std::fmt;
use std::str::FromStr;

use super::energy::{
    FixedCorotated, Hyperelastic, LinearElastic, NeoHookean, StVenantKirchhoff, StableNeoHookean,
    StableNeoHookeanSimple,
};
use crate::error::{Error, Result};

/// Poisson ratios above this trigger a warning: `lambda / mu` exceeds about 50 and
/// linear tetrahedra lock volumetrically.
pub const NEARLY_INCOMPRESSIBLE_POISSON: f64 = 0.49;

/// Lamé parameters (Pa).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lame {
    /// First Lamé parameter `lambda` (Pa).
    pub lambda: f64,
    /// Shear modulus `mu` (Pa).
    pub mu: f64,
}

impl Lame {
    /// Lamé parameters from Young's modulus `E` (Pa, `E > 0`) and Poisson's ratio
    /// (`-1 < nu < 0.5`); errors name `youngs_modulus` or `poisson_ratio`. Logs a warning
    /// for `nu` above [`NEARLY_INCOMPRESSIBLE_POISSON`].
    pub fn from_young_poisson(youngs_modulus: f64, poisson_ratio: f64) -> Result<Self> {
        if !(youngs_modulus.is_finite() && youngs_modulus > 0.0) {
            return Err(Error::invalid_parameter(
                "youngs_modulus",
                format!("Young's modulus must be positive and finite, got {youngs_modulus}"),
            ));
        }
        if !(poisson_ratio > -1.0 && poisson_ratio < 0.5) {
            return Err(Error::invalid_parameter(
                "poisson_ratio",
                format!("Poisson's ratio must lie in (-1, 0.5), got {poisson_ratio}"),
            ));
        }
        if poisson_ratio > NEARLY_INCOMPRESSIBLE_POISSON {
            log::warn!(
                "poisson_ratio {poisson_ratio} is close to 0.5: the material is nearly incompressible and linear tetrahedra will lock"
            );
        }
        let (e, nu) = (youngs_modulus, poisson_ratio);
        Ok(Lame {
            mu: e / (2.0 * (1.0 + nu)),
            lambda: e * nu / ((1.0 + nu) * (1.0 - 2.0 * nu)),
        })
    }

    /// Lamé parameters given directly; requires `mu > 0` and a positive bulk modulus
    /// `lambda + 2 mu / 3 > 0` (errors name `mu` or `lambda`).
    pub fn new(lambda: f64, mu: f64) -> Result<Self> {
        if !(mu.is_finite() && mu > 0.0) {
            return Err(Error::invalid_parameter(
                "mu",
                format!("the shear modulus must be positive and finite, got {mu}"),
            ));
        }
        if !(lambda.is_finite() && lambda + 2.0 * mu / 3.0 > 0.0) {
            return Err(Error::invalid_parameter(
                "lambda",
                format!(
                    "the bulk modulus lambda + 2 mu / 3 must be positive, got lambda = {lambda}"
                ),
            ));
        }
        Ok(Lame { lambda, mu })
    }

    /// Young's modulus `E = mu (3 lambda + 2 mu) / (lambda + mu)`.
    pub fn youngs_modulus(&self) -> f64 {
        self.mu * (3.0 * self.lambda + 2.0 * self.mu) / (self.lambda + self.mu)
    }

    /// Poisson's ratio `nu = lambda / (2 (lambda + mu))`.
    pub fn poisson_ratio(&self) -> f64 {
        self.lambda / (2.0 * (self.lambda + self.mu))
    }

    /// The Stable Neo-Hookean reparametrization of Smith, de Goes and Kim (2018):
    /// `mu' = 4 mu / 3`, `lambda' = lambda + 5 mu / 6`, so that the energy with
    /// `alpha = 1 + 3 mu' / (4 lambda')` linearizes at rest to linear elasticity with the
    /// original `(lambda, mu)`.
    pub fn stable_neo_hookean_mapping(&self) -> Lame {
        Lame {
            mu: 4.0 * self.mu / 3.0,
            lambda: self.lambda + 5.0 * self.mu / 6.0,
        }
    }

    /// The analogous mapping for the simple Stable Neo-Hookean energy
    /// (`alpha = 1 + mu / lambda`, no log term): its linearization at rest is
    /// `mu (dF + dF^T) + (lambda - mu) tr(dF) I`, so `lambda' = lambda + mu`, `mu' = mu`.
    pub fn stable_neo_hookean_simple_mapping(&self) -> Lame {
        Lame {
            mu: self.mu,
            lambda: self.lambda + self.mu,
        }
    }
}

/// The hyperelastic models (see [`super::energy`] for their formulas).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Model {
    /// Small-strain linear elasticity (`linear`).
    Linear,
    /// Fixed corotated, Stomakhin et al. 2012 (`fixed-corotated`).
    FixedCorotated,
    /// Saint Venant-Kirchhoff (`stvk`).
    Stvk,
    /// Compressible Neo-Hookean with the `log J` volume term (`neo-hookean`).
    NeoHookean,
    /// Stable Neo-Hookean, Smith, de Goes and Kim 2018 (`stable-neo-hookean`).
    StableNeoHookean,
    /// Stable Neo-Hookean without the log term, `alpha = 1 + mu / lambda`
    /// (`stable-neo-hookean-simple`).
    StableNeoHookeanSimple,
}

impl Model {
    /// Every model, in the order of the documentation.
    pub const ALL: [Model; 6] = [
        Model::Linear,
        Model::FixedCorotated,
        Model::Stvk,
        Model::NeoHookean,
        Model::StableNeoHookean,
        Model::StableNeoHookeanSimple,
    ];

    /// The model's name as scene files write it (kebab case).
    pub fn name(self) -> &'static str {
        match self {
            Model::Linear => "linear",
            Model::FixedCorotated => "fixed-corotated",
            Model::Stvk => "stvk",
            Model::NeoHookean => "neo-hookean",
            Model::StableNeoHookean => "stable-neo-hookean",
            Model::StableNeoHookeanSimple => "stable-neo-hookean-simple",
        }
    }

    /// Parses a model name (kebab or snake case); an unknown name is an error that names
    /// `field` and lists the valid names.
    pub fn parse(name: &str, field: &'static str) -> Result<Self> {
        let normalized = name.trim().to_ascii_lowercase().replace('_', "-");
        Model::ALL
            .into_iter()
            .find(|m| m.name() == normalized)
            .ok_or_else(|| Error::UnknownMaterial {
                field,
                name: name.to_string(),
            })
    }
}

impl fmt::Display for Model {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Model {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        Model::parse(s, "model")
    }
}

/// One of the six energies, chosen at run time (a scene file's `model`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Material {
    /// [`LinearElastic`].
    Linear(LinearElastic),
    /// [`FixedCorotated`].
    FixedCorotated(FixedCorotated),
    /// [`StVenantKirchhoff`].
    Stvk(StVenantKirchhoff),
    /// [`NeoHookean`].
    NeoHookean(NeoHookean),
    /// [`StableNeoHookean`].
    StableNeoHookean(StableNeoHookean),
    /// [`StableNeoHookeanSimple`].
    StableNeoHookeanSimple(StableNeoHookeanSimple),
}

impl Material {
    /// The energy of `model` with the Lamé parameters used as given in its formula.
    pub fn new(model: Model, lame: Lame) -> Result<Self> {
        Ok(match model {
            Model::Linear => Material::Linear(LinearElastic { lame }),
            Model::FixedCorotated => Material::FixedCorotated(FixedCorotated { lame }),
            Model::Stvk => Material::Stvk(StVenantKirchhoff { lame }),
            Model::NeoHookean => Material::NeoHookean(NeoHookean { lame }),
            Model::StableNeoHookean => Material::StableNeoHookean(StableNeoHookean::new(lame)?),
            Model::StableNeoHookeanSimple => {
                Material::StableNeoHookeanSimple(StableNeoHookeanSimple::new(lame)?)
            }
        })
    }

    /// The energy of `model` whose linearization at rest is linear elasticity with
    /// `lame`: the Stable Neo-Hookean energies get the reparametrizations
    /// [`Lame::stable_neo_hookean_mapping`] and [`Lame::stable_neo_hookean_simple_mapping`];
    /// the others linearize to it already.
    pub fn linearizing_to(model: Model, lame: Lame) -> Result<Self> {
        match model {
            Model::StableNeoHookean => Material::new(model, lame.stable_neo_hookean_mapping()),
            Model::StableNeoHookeanSimple => {
                Material::new(model, lame.stable_neo_hookean_simple_mapping())
            }
            _ => Material::new(model, lame),
        }
    }

    /// Which model this is.
    pub fn model(&self) -> Model {
        match self {
            Material::Linear(_) => Model::Linear,
            Material::FixedCorotated(_) => Model::FixedCorotated,
            Material::Stvk(_) => Model::Stvk,
            Material::NeoHookean(_) => Model::NeoHookean,
            Material::StableNeoHookean(_) => Model::StableNeoHookean,
            Material::StableNeoHookeanSimple(_) => Model::StableNeoHookeanSimple,
        }
    }

    /// The energy behind the enum, for the calls that need no static dispatch.
    pub(super) fn inner(&self) -> &dyn Hyperelastic {
        match self {
            Material::Linear(m) => m,
            Material::FixedCorotated(m) => m,
            Material::Stvk(m) => m,
            Material::NeoHookean(m) => m,
            Material::StableNeoHookean(m) => m,
            Material::StableNeoHookeanSimple(m) => m,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn young_poisson_round_trip_and_validation() {
        let l = Lame::from_young_poisson(1e6, 0.45).unwrap();
        assert!((l.mu - 1e6 / 2.9).abs() < 1e-6);
        assert!((l.youngs_modulus() - 1e6).abs() < 1e-6);
        assert!((l.poisson_ratio() - 0.45).abs() < 1e-14);
        for (e, nu, field) in [
            (-1.0, 0.3, "youngs_modulus"),
            (f64::NAN, 0.3, "youngs_modulus"),
            (1.0, 0.5, "poisson_ratio"),
            (1.0, -1.0, "poisson_ratio"),
            (1.0, f64::NAN, "poisson_ratio"),
        ] {
            match Lame::from_young_poisson(e, nu) {
                Err(Error::InvalidParameter { name, .. }) => assert_eq!(name, field),
                other => panic!("({e}, {nu}) gave {other:?}"),
            }
        }
        assert!(matches!(
            Lame::new(1.0, 0.0),
            Err(Error::InvalidParameter { name: "mu", .. })
        ));
    }

    #[test]
    fn model_names_parse_and_unknown_names_the_field() {
        for m in Model::ALL {
            assert_eq!(Model::parse(m.name(), "model").unwrap(), m);
        }
        assert_eq!(
            Model::parse("Stable_Neo_Hookean", "m").unwrap(),
            Model::StableNeoHookean
        );
        let e = Model::parse("mooney", "material.model").unwrap_err();
        assert!(e.to_string().contains("material.model"), "{e}");
        assert!(e.to_string().contains("mooney"), "{e}");
    }
}
