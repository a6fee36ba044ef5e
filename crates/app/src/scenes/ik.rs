//! "Inverse kinematics": drag the target; the chain follows with the chosen solver.
//!
//! Two-bone IK is the closed form of the triangle (law of cosines, with a pole for the
//! bending plane); CCD (Wang and Chen 1991) turns one joint at a time towards the target;
//! FABRIK (Aristidou and Lasenby 2011) moves joint positions forwards and backwards along
//! the chain; damped least squares (Wampler 1986; Nakamura and Hanafusa 1986) steps with
//! `dq = J^T (J J^T + lambda^2 I)^-1 e`.

use glam::{DQuat, DVec3, Vec3};
use sinew_geometry::TriMesh;
use sinew_solver::ik::Target;
use sinew_solver::ik::{
    CcdSolver, Chain, DlsParams, DlsSolver, FabrikSolver, Frame, IkParams, IkStatus, JointKind,
    TwoBoneIk,
};

use super::default_mesh::bone_mesh;
use super::{Overlay, Scene};

/// The IK solvers of the selector.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum IkMethod {
    /// Closed-form two-bone IK.
    TwoBone,
    /// Cyclic coordinate descent.
    Ccd,
    /// Forward and backward reaching IK.
    Fabrik,
    /// Damped least squares on the Jacobian.
    Dls,
}

impl IkMethod {
    /// Every method, in the order of the selector.
    pub const ALL: [IkMethod; 4] = [
        IkMethod::TwoBone,
        IkMethod::Ccd,
        IkMethod::Fabrik,
        IkMethod::Dls,
    ];

    /// The selector's label.
    pub fn label(self) -> &'static str {
        match self {
            IkMethod::TwoBone => "Two-bone",
            IkMethod::Ccd => "CCD",
            IkMethod::Fabrik => "FABRIK",
            IkMethod::Dls => "DLS",
        }
    }
}

enum Solver {
    TwoBone(TwoBoneIk),
    Ccd(CcdSolver),
    Fabrik(FabrikSolver),
    Dls(Box<DlsSolver>),
}

/// The scene.
pub struct IkScene {
    method: IkMethod,
    chain: Option<Chain>,
    solver: Option<Solver>,
    target: DVec3,
    /// Bending direction of the two-bone solver.
    pole: DVec3,
    status: Option<IkStatus>,
    /// Move the target on a circle over time (else only by dragging).
    animate: bool,
    time: f32,
    /// Solid bones of the chain (the scene's mesh), rebuilt after each solve.
    mesh: TriMesh,
    revision: u64,
    error: Option<String>,
}

impl Default for IkScene {
    fn default() -> Self {
        Self::new()
    }
}

impl IkScene {
    /// The scene's name.
    pub const NAME: &'static str = "Inverse kinematics";

    /// A FABRIK chain reaching for a target up and to the right.
    pub fn new() -> Self {
        let mut scene = IkScene {
            method: IkMethod::Fabrik,
            chain: None,
            solver: None,
            target: DVec3::new(1.2, 1.1, 0.4),
            pole: DVec3::new(0.0, 0.0, 1.0),
            status: None,
            animate: false,
            time: 0.0,
            mesh: TriMesh::default(),
            revision: 0,
            error: None,
        };
        scene.set_method(IkMethod::Fabrik);
        scene
    }

    /// Rebuilds the chain for `method` (two bones of 1 m for two-bone IK, five of 0.4 m
    /// otherwise), straight along +x, and solves.
    pub fn set_method(&mut self, method: IkMethod) {
        self.method = method;
        let (links, length) = match method {
            IkMethod::TwoBone => (2, 1.0),
            _ => (5, 0.4),
        };
        let mut offsets = vec![DVec3::ZERO];
        offsets.extend(std::iter::repeat_n(DVec3::new(length, 0.0, 0.0), links - 1));
        let kinds = vec![JointKind::ball(); links];
        let base = Frame::new(DVec3::ZERO, DQuat::IDENTITY);
        let built =
            Chain::serial(base, &offsets, &kinds, DVec3::new(length, 0.0, 0.0)).and_then(|chain| {
                let params = IkParams {
                    tolerance: 1e-4,
                    max_iterations: 50,
                };
                let solver = match method {
                    IkMethod::TwoBone => Solver::TwoBone(TwoBoneIk::new(&chain, 0, 1, 0, params)?),
                    IkMethod::Ccd => Solver::Ccd(CcdSolver::new(&chain, 0, params)?),
                    IkMethod::Fabrik => Solver::Fabrik(FabrikSolver::new(&chain, 0, params)?),
                    IkMethod::Dls => Solver::Dls(Box::new(DlsSolver::new(
                        &chain,
                        DlsParams {
                            tolerance: 1e-4,
                            max_iterations: 50,
                            ..DlsParams::default()
                        },
                    )?)),
                };
                Ok((chain, solver))
            });
        match built {
            Ok((chain, solver)) => {
                self.chain = Some(chain);
                self.solver = Some(solver);
                self.error = None;
                self.solve();
            }
            Err(error) => self.error = Some(error.to_string()),
        }
    }

    /// Runs the solver towards the target.
    pub fn solve(&mut self) {
        let (Some(chain), Some(solver)) = (&mut self.chain, &mut self.solver) else {
            return;
        };
        let result = match solver {
            Solver::TwoBone(ik) => ik.solve(chain, self.target, self.pole),
            Solver::Ccd(ik) => ik.solve(chain, self.target),
            Solver::Fabrik(ik) => ik.solve(chain, self.target),
            Solver::Dls(ik) => ik.solve(chain, &[Target::new(self.target)]),
        };
        match result {
            Ok(status) => self.status = Some(status),
            Err(error) => self.error = Some(error.to_string()),
        }
        let joints = chain.joint_positions();
        let mut segments: Vec<(DVec3, DVec3)> = joints.windows(2).map(|w| (w[0], w[1])).collect();
        if let Some(&last) = joints.last() {
            segments.push((last, chain.effector_position(0)));
        }
        self.mesh = bone_mesh(&segments, 0.045);
        self.revision += 1;
    }

    /// Moves the target and solves.
    pub fn set_target(&mut self, target: DVec3) {
        if target.is_finite() {
            self.target = target;
            self.solve();
        }
    }

    /// Where the chain's tip is.
    pub fn effector(&self) -> Option<DVec3> {
        self.chain.as_ref().map(|c| c.effector_position(0))
    }
}

impl Scene for IkScene {
    fn name(&self) -> &'static str {
        Self::NAME
    }

    fn error(&self) -> Option<&str> {
        self.error.as_deref()
    }

    fn ui(&mut self, ui: &mut egui::Ui) {
        let mut method = self.method;
        ui.horizontal(|ui| {
            for m in IkMethod::ALL {
                ui.selectable_value(&mut method, m, m.label());
            }
        });
        if method != self.method {
            self.set_method(method);
        }
        ui.label("Drag the pink square (the target).");
        ui.checkbox(&mut self.animate, "Move the target on a circle");
        if let Some(status) = &self.status {
            ui.label(format!(
                "{}: {} iterations, residual {:.2e} m",
                if status.is_converged() {
                    "converged"
                } else {
                    "not converged"
                },
                status.iterations(),
                status.residual()
            ));
        }
        if let Some(chain) = &self.chain {
            ui.label(format!("Reach {:.2} m", chain.reach(0)));
        }
        if let Some(error) = &self.error {
            ui.colored_label(ui.visuals().error_fg_color, error);
        }
    }

    fn step(&mut self, dt: f32) {
        if self.animate && dt > 0.0 {
            self.time += dt;
            let angle = 0.8 * self.time;
            self.set_target(DVec3::new(
                0.9 + 0.5 * f64::from(angle.cos()),
                0.9 + 0.5 * f64::from(angle.sin()),
                0.3 * f64::from((0.5 * angle).sin()),
            ));
        }
    }

    fn mesh(&self) -> &TriMesh {
        &self.mesh
    }

    fn mesh_revision(&self) -> u64 {
        self.revision
    }

    fn overlay(&self, overlay: &mut Overlay) {
        let Some(chain) = &self.chain else {
            return;
        };
        let bone = Vec3::new(0.95, 0.8, 0.3);
        let joints = chain.joint_positions();
        for pair in joints.windows(2) {
            overlay.line_on_top(pair[0].as_vec3(), pair[1].as_vec3(), bone);
        }
        if let Some(&last) = joints.last() {
            overlay.line_on_top(last.as_vec3(), chain.effector_position(0).as_vec3(), bone);
        }
        for joint in joints {
            overlay.point(joint.as_vec3(), Vec3::new(0.2, 0.9, 1.0), 8.0);
        }
        overlay.point(
            chain.effector_position(0).as_vec3(),
            Vec3::new(0.3, 1.0, 0.3),
            7.0,
        );
    }

    fn handles(&self, out: &mut Vec<Vec3>) {
        out.push(self.target.as_vec3());
    }

    fn drag_to(&mut self, _handle: usize, world: Vec3) {
        self.set_target(world.as_dvec3());
    }

    fn focus(&self) -> Option<(Vec3, f32)> {
        Some((Vec3::new(0.7, 0.6, 0.0), 1.1))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_solver_reaches_a_reachable_target() {
        let mut scene = IkScene::new();
        for method in IkMethod::ALL {
            scene.set_method(method);
            assert!(scene.error.is_none(), "{method:?}: {:?}", scene.error);
            let target = DVec3::new(0.9, 0.8, 0.3);
            scene.set_target(target);
            let tip = scene.effector().expect("chain");
            assert!(
                tip.distance(target) < 2e-3,
                "{method:?}: tip {tip} target {target}"
            );
        }
    }

    #[test]
    fn an_unreachable_target_leaves_the_chain_stretched_towards_it() {
        let mut scene = IkScene::new();
        scene.set_method(IkMethod::TwoBone);
        let target = DVec3::new(0.0, 5.0, 0.0);
        scene.set_target(target);
        let tip = scene.effector().expect("chain");
        assert!((tip.length() - 2.0).abs() < 1e-6, "fully extended: {tip}");
        assert!(tip.normalize().dot(DVec3::Y) > 0.999);
    }
}
