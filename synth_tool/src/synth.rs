//! The whole synthesis: CCL + shaping, optional refinement, certificate, sampled-data check.

use std::time::Instant;

use formation_core::config::{DesignMode, Formation, Formulation, SynthesisSpec};
use formation_core::{FormationModel, PoleAnalysis, Region};

use crate::ccl::{self, CclResult, Iteration};
use crate::certify::{self, Certificate};
use crate::error::{Result, SynthError};
use crate::lmi::{self, ParamSpace, SdpBackend};

/// Everything a synthesis run produces.
#[derive(Debug, Clone)]
pub struct SynthOutput {
    /// The CCL stage.
    pub ccl: CclResult,
    /// The refinement stage, when run.
    pub refine: Option<crate::refine::RefineResult>,
    /// Final controller (design model).
    pub controller: formation_core::Controller,
    /// Region certified for the final controller.
    pub region: Region,
    /// Damping floor of the certified disc (sigma/damping shaping and refinement).
    pub damping_floor: Option<f64>,
    /// Final pole analysis.
    pub analysis: PoleAnalysis,
    /// Certificate.
    pub certificate: Certificate,
    /// Sampled-data check.
    pub sampled: Option<crate::analysis::SampledCheck>,
    /// Wall time, s.
    pub seconds: f64,
    /// Formulation used.
    pub formulation: Formulation,
    /// Full history (CCL then refinement).
    pub history: Vec<Iteration>,
    /// Figures over the set of graphs and lags (when the set is more than the formation's
    /// graph at lag 0; [`crate::robust`]).
    pub set: Option<crate::robust::SetReport>,
    /// Peak |u| of every scenario of the formation file with the final gains.
    pub peak_commands: Vec<crate::robust::PeakCommand>,
    /// What was done to the initial controller for `max_feedthrough` (None: nothing needed).
    pub feedthrough_note: Option<String>,
}

/// Options that the command line may override.
#[derive(Debug, Clone, Default)]
pub struct Overrides {
    /// Formulation.
    pub formulation: Option<Formulation>,
    /// Run the refinement with this damping floor.
    pub refine_min_damping: Option<f64>,
    /// Force refinement on.
    pub refine: bool,
    /// Sampled-data check rate.
    pub dt: Option<f64>,
    /// Refuse an initial controller outside the initial region (`--strict-start`).
    pub strict_start: bool,
}

/// Runs the synthesis configured in `formation.synthesis`.
pub fn synthesize(
    formation: &Formation,
    ov: &Overrides,
    backend: &mut dyn SdpBackend,
    progress: ccl::Progress<'_>,
) -> Result<SynthOutput> {
    let t0 = Instant::now();
    let spec: SynthesisSpec = formation.synthesis.clone().ok_or_else(|| {
        SynthError::Spec(format!("{}: no `synthesis:` section", formation.source))
    })?;
    let initial = formation.initial_controller.clone().ok_or_else(|| {
        SynthError::Spec(format!("{}: no `initial_controller:`", formation.source))
    })?;
    let region0 = formation
        .region
        .ok_or_else(|| SynthError::Spec(format!("{}: no `region:`", formation.source)))?;
    let formulation = ov.formulation.unwrap_or(spec.formulation);
    let n = lmi::design_dof(spec.design, formation.dof);
    if initial.dof() != n {
        return Err(SynthError::Spec(format!(
            "initial controller has n = {} but design {:?} needs n = {n}",
            initial.dof(),
            spec.design
        )));
    }
    let model = FormationModel::new(&formation.graph)?;
    let space = ParamSpace::new(n, initial.order(), spec.integral_action);
    let set = crate::robust::BlockSet::from_formation(formation)?;
    let blocks = set.blocks(&space, formulation)?;
    let (initial, feedthrough_note) = crate::robust::fit_feedthrough(
        &initial,
        spec.max_feedthrough,
        &blocks,
        &space,
        &region0,
        ov.strict_start || spec.strict_start,
    )?;
    let ccl_res = crate::start::run_ccl_start(
        &model,
        &space,
        &blocks,
        &spec,
        &initial,
        region0,
        ov.strict_start || spec.strict_start,
        backend,
        progress,
    )?;
    let mut controller = ccl_res.controller.clone();
    let mut region = ccl_res.region;
    let mut damping_floor = ccl_res.damping_floor;
    let mut history = ccl_res.history.clone();
    let refine_cfg = spec.refine.clone();
    let want_refine = ov.refine
        || ov.refine_min_damping.is_some()
        || refine_cfg.as_ref().is_some_and(|r| r.enabled);
    let refine = if want_refine {
        let zeta = ov
            .refine_min_damping
            .or(refine_cfg.as_ref().map(|r| r.min_damping))
            .unwrap_or(0.5);
        let mut rspec = spec.clone();
        if let Some(r) = &refine_cfg {
            rspec.shaping.max_iterations = r.max_iterations;
        }
        let rr = crate::refine::refine(
            &space,
            &blocks,
            &controller,
            region,
            zeta,
            rspec.shaping.max_iterations,
            spec.max_feedthrough,
            progress,
            t0,
        )?;
        if let Some(best) = &rr.accepted {
            controller = best.0.clone();
            region = best.1;
            // the refined region is not a disc of the floor: the floor is a pole property
            damping_floor = None;
        }
        let offset = history.last().map_or(0, |it| it.iteration);
        history.extend(rr.history.iter().cloned().map(|mut it| {
            it.iteration += offset;
            it
        }));
        Some(rr)
    } else {
        None
    };
    let poles = model.formation_poles(&controller)?;
    let analysis = PoleAnalysis::new(poles, &controller)?;
    let mats = ccl::block_matrices(&blocks, &space, &controller);
    // the certificate covers every block of the set, and so does the pole test
    let set_poles = ccl::block_poles(&blocks, &space.theta(&controller))?;
    let certificate = certify::certify(&mats, &region, &set_poles);
    let set_report = if set.is_plain() {
        None
    } else {
        Some(crate::robust::analyze_set(
            &set,
            &controller,
            &formation.shape,
        )?)
    };
    let peak_commands = crate::robust::peak_commands(formation, &controller)?;
    let dt = ov.dt.unwrap_or(spec.check_dt);
    let sp = crate::sampled::sampled_poles(&model, &controller, dt)?;
    let spa = PoleAnalysis::new(sp, &controller)?;
    let sampled = Some(crate::analysis::SampledCheck {
        dt,
        poles: spa.poles.iter().map(|z| [z.re, z.im]).collect(),
        dominant_pole_real: spa.dominant_pole_real,
        worst_damping: spa.worst_damping,
        in_regions: vec![spa.in_region(&region)],
    });
    let _ = DesignMode::PerAxis;
    Ok(SynthOutput {
        ccl: ccl_res,
        refine,
        controller,
        region,
        damping_floor,
        analysis,
        certificate,
        sampled,
        seconds: t0.elapsed().as_secs_f64(),
        formulation,
        history,
        set: set_report,
        peak_commands,
        feedthrough_note,
    })
}
