//! report.md: the summary, parameters, method, Table 1 per load direction, the claim
//! check, the variants and the list of files. Which variant is exact and what the
//! claims compare come from the spec; the paper's printed numbers from `crate::paper`.

use std::fmt::Write as _;

use crate::paper;
use crate::report::{table1_markdown, MarkdownDoc};

use super::super::{direction_tag, ClaimCheck, DynamicRun, Validation};
use super::csv::forces_csv_name;
use super::format::{fmt_angle, fmt_n, fmt_ratio, verdict};
use super::summary::max_error_over_peak;

/// The whole report, section by section.
pub(super) fn report_markdown(v: &Validation, figures: &[String]) -> MarkdownDoc {
    let mut doc = MarkdownDoc::new();
    doc.heading(1, &format!("Validation run: `{}`", v.linkage));
    doc.paragraph(&format!(
        "The validation of Liang et al., *Machines* 2023, 11, 9, Section 5, repeated on the linkage \
         spec `{}` with its generated kinematics and dynamics. The paper's ADAMS virtual prototype is \
         replaced by this project's independent numeric multibody simulator (`linkgen::reference`), \
         which reads only the spec. Written by `linkgen validate`; every number below was computed by \
         this run, none is copied from the paper except where marked \"paper\".",
        v.spec_path.display()
    ));
    summary_section(&mut doc, v);
    parameters_section(&mut doc, v);
    method_section(&mut doc);
    ik_section(&mut doc, v, figures);
    kinematics_section(&mut doc, v, figures);
    dynamics_section(&mut doc, v, figures);
    variants_section(&mut doc, v);
    files_section(&mut doc, v, figures);
    doc
}

/// "met" / "not met" for every claim, joined.
fn verdicts_text(c: &ClaimCheck) -> String {
    let parts: Vec<String> = c
        .verdicts
        .iter()
        .map(|vd| format!("{}: **{}**", vd.statement, if vd.met { "met" } else { "not met" }))
        .collect();
    parts.join("; ")
}

/// The exact variant's worst error over the peak force, for the summary.
fn exact_summary(v: &Validation, run: &DynamicRun) -> Option<String> {
    let exact = run.variant(v.exact.as_deref()?)?;
    Some(format!(
        "; {} (the spec's exact variant) has max error {:.2e} × the peak force ({:.0} N)",
        exact.label,
        max_error_over_peak(run, &exact.name),
        run.peak_force
    ))
}

fn summary_section(doc: &mut MarkdownDoc, v: &Validation) {
    let k = &v.kinematics;
    let pk = paper::KINEMATIC_ERRORS;
    doc.heading(2, "Summary");
    let mut bullets = vec![format!(
        "Kinematic validation (Section 5.1): the reference simulator, driven by the inverse-kinematics \
         drive motion, follows the planned tip path with x0 error avg {:.2e} m / max {:.2e} m and y0 \
         error avg {:.2e} m / max {:.2e} m (paper, ADAMS: x0 {:.2e} / {:.2e} m, y0 {:.2e} / {:.2e} m).",
        k.stats_x.avg, k.stats_x.max, k.stats_y.avg, k.stats_y.max, pk[0], pk[1], pk[2], pk[3]
    )];
    for (i, run) in v.runs.iter().enumerate() {
        let main = if i == 0 { "main run" } else { "second run" };
        let mut s = format!("Dynamic validation, {main}, φ_R = {}: ", fmt_angle(run.phi_r));
        match run.claim_check() {
            Ok(cc) => {
                let _ = write!(s, "the claims: {}", verdicts_text(&cc));
            }
            Err(why) => {
                let _ = write!(s, "no claim is checked (the run {why})");
            }
        }
        if let Some(e) = exact_summary(v, run) {
            s.push_str(&e);
        }
        s.push('.');
        bullets.push(s);
    }
    doc.bullets(&bullets);
}

fn parameters_section(doc: &mut MarkdownDoc, v: &Validation) {
    let c = &v.config;
    let sp = &c.sources;
    doc.heading(2, "Parameters of this run");
    let dt = c.t_max / (c.samples as f64 - 1.0);
    let variants: Vec<String> = v
        .variants
        .iter()
        .map(|vi| format!("`{}` ({})", vi.name, vi.label))
        .collect();
    let dirs: Vec<String> = c.phi_r.iter().map(|p| fmt_angle(*p)).collect();
    let rows = vec![
        vec!["spec".into(), format!("`{}`", v.spec_path.display()), "--spec".into()],
        vec![
            "linkage (compiled)".into(),
            format!("`{}`", v.linkage),
            "spec file stem".into(),
        ],
        vec![
            "variants".into(),
            variants.join(", "),
            "--variants (default: all)".into(),
        ],
        vec![
            "masses, centres of mass, inertias".into(),
            sp.params.clone(),
            "--params (default: the spec's)".into(),
        ],
        vec!["ζ (Eq. 43)".into(), format!("{} m", c.zeta), sp.trajectory.clone()],
        vec!["t_max".into(), format!("{} s", c.t_max), sp.trajectory.clone()],
        vec![
            "θ_tip1 (attitude at t_max/2)".into(),
            format!("{} rad", c.attitude_peak),
            sp.trajectory.clone(),
        ],
        vec![
            "θ_tip0 (attitude at t = 0)".into(),
            format!("{:.3e} rad", v.plan.attitude_start),
            "the dig pose (reference configuration)".into(),
        ],
        vec![
            "(x0, y0), start of the cardioid".into(),
            format!("({:.6}, {:.6}) m", v.plan.start[0], v.plan.start[1]),
            "the tip at the dig pose (s_v = 0)".into(),
        ],
        vec!["ξ".into(), format!("{} N", c.xi), sp.load.clone()],
        vec![
            "load law".into(),
            format!("`{}`: {}", c.profile.name(), c.profile.formula()),
            sp.load.clone(),
        ],
        vec![
            "φ_R (one run each; first = main)".into(),
            dirs.join("; "),
            format!("{} (--phi-r); the printed 3π/2 is always added", sp.load),
        ],
        vec![
            "φ0 (ground pitch)".into(),
            fmt_angle(c.phi0),
            "--phi0 (default 0)".into(),
        ],
        vec![
            "samples".into(),
            format!("{} over [0, t_max], Δt = {dt} s", c.samples),
            "--samples".into(),
        ],
        vec![
            "load point R / tip".into(),
            format!("`{}` / `{}`", v.load_point, v.tip_point),
            "spec [markers]".into(),
        ],
    ];
    doc.table(&["parameter", "value", "source"], &rows);
    doc.paragraph(paper::load_law_note(c.profile));
    doc.paragraph(paper::LOAD_DIRECTION_NOTE);
}

fn method_section(doc: &mut MarkdownDoc) {
    doc.heading(2, "How the run works");
    doc.bullets(&[
        "Plan (Eqs. 43–44): the cardioid ρ = ζ(1 − sin θ) with θ = 3π/2 − 2πt/t_max, run once \
         clockwise from its lowest point (x0, y0); attitude θ_tip(t) = (θ_tip0 − θ_tip1)(2t/t_max − 1)² \
         + θ_tip1. Positions, rates and accelerations are exact (closed form).",
        "Inverse kinematics (Eqs. 6, 7, 14): Newton on the generated tip pose (x, y, attitude) with its \
         Jacobian, warm-started from the previous sample (the first from the dig pose); q̇ = J⁻¹ṗ, \
         q̈ = J⁻¹(p̈ − b) with the bias b from the generated `tip` at the true q̇ and q̈ = 0; then the \
         generated `drive_from_joint` gives s_v, l_lift, l_tilt with exact derivatives. Every sample \
         is checked against the spec's cylinder strokes; nothing is clipped.",
        "Kinematic validation: the reference simulator (absolute coordinates, Newton–Raphson on the \
         constraints) is driven by that drive motion without load; its tip is compared with the plan.",
        "Dynamic validation: the added force acts at the spec's load point R along φ_R; the reference \
         solves the inverse dynamics (massless cylinders) for F_vehicle, F_lift, F_tilt. Each variant's \
         Φ_d2 (Eq. 42) then estimates F_vehicle and F_buck from the IK drive motion and the reference's \
         F_lift, F_tilt; errors are against the reference F_vehicle and the applied F_buck,x0, F_buck,y0.",
        "Table 1 statistics: error_avg = mean |e|, error_max = max |e| over all samples.",
    ]);
}

fn ik_section(doc: &mut MarkdownDoc, v: &Validation, figures: &[String]) {
    let k = &v.kinematics;
    doc.heading(2, "Inverse kinematics and strokes");
    let rd = v.reference_drive;
    let rj = v.reference_joint;
    let [j0, j1, j2] = &v.joint_names;
    doc.paragraph(&format!(
        "Dig pose (reference configuration): drive ({j0}, l_{}, l_{}) = ({:.6}, {:.6}, {:.6}) m, joint \
         ({j0}, {j1}, {j2}) = ({:.6} m, {:.6} rad, {:.6} rad). The tip there is the cardioid's start \
         (x0, y0) = ({:.6}, {:.6}) m, attitude θ_tip0 = {:.3e} rad. Newton used at most {} iterations per \
         sample; the generated tip pose matches the plan to {:.2e} (m or rad, max over samples).",
        v.cylinder_names[0],
        v.cylinder_names[1],
        rd[0],
        rd[1],
        rd[2],
        rj[0],
        rj[1],
        rj[2],
        v.plan.start[0],
        v.plan.start[1],
        v.plan.attitude_start,
        v.motion.iter().map(|s| s.iterations).max().unwrap_or(0),
        k.max_ik_residual
    ));
    let stroke_rows: Vec<Vec<String>> = v
        .strokes
        .iter()
        .zip(v.stroke_use())
        .map(|(s, (lo, hi))| {
            vec![
                s.cylinder.clone(),
                format!("[{}, {}]", s.min, s.max),
                format!("{lo:.4}"),
                format!("{hi:.4}"),
                format!("{:.1} mm", 1e3 * (lo - s.min)),
                format!("{:.1} mm", 1e3 * (s.max - hi)),
            ]
        })
        .collect();
    doc.table(
        &[
            "cylinder",
            "stroke (m)",
            "min used (m)",
            "max used (m)",
            "margin at min",
            "margin at max",
        ],
        &stroke_rows,
    );
    if figures.iter().any(|f| f.starts_with("fig09")) {
        doc.image("Fig. 9: drive accelerations", "fig09_drive_accelerations.png");
    }
}

fn kinematics_section(doc: &mut MarkdownDoc, v: &Validation, figures: &[String]) {
    let k = &v.kinematics;
    let pk = paper::KINEMATIC_ERRORS;
    doc.heading(2, "Kinematic validation (Section 5.1, Figs. 10–11)");
    doc.table(
        &[
            "coordinate",
            "error_avg (m)",
            "error_max (m)",
            "paper error_avg (m)",
            "paper error_max (m)",
        ],
        &[("x0", &k.stats_x, &pk[0..2]), ("y0", &k.stats_y, &pk[2..4])].map(|(axis, ours, paper)| {
            vec![
                axis.to_string(),
                format!("{:.3e}", ours.avg),
                format!("{:.3e}", ours.max),
                format!("{:.2e}", paper[0]),
                format!("{:.2e}", paper[1]),
            ]
        }),
    );
    doc.paragraph(&format!(
        "Also from the reference: max attitude error {:.2e} rad, max tip velocity error {:.2e} m/s, \
         max tip acceleration error {:.2e} m/s² (so the IK's drive rates and accelerations are right \
         too, not only its positions). Here the plan, the IK and the reference are all evaluated at \
         the same instants and solved to near machine precision, so the errors are set by the two \
         Newton solvers' stopping tolerances (the steps in Fig. 11 are where the reference takes one \
         iteration more or less); the paper's ADAMS errors (~1e-4 m) include ADAMS's integration and \
         interpolation, so the two are not comparable beyond both being negligible.",
        k.max_attitude_error, k.max_velocity_error, k.max_acceleration_error
    ));
    if figures.iter().any(|f| f.starts_with("fig10")) {
        doc.image("Fig. 10: planned vs calculated tip path", "fig10_tip_path.png");
        doc.image("Fig. 11: tip path errors", "fig11_tip_errors.png");
    }
}

fn dynamics_section(doc: &mut MarkdownDoc, v: &Validation, figures: &[String]) {
    doc.heading(2, "Dynamic validation (Section 5.2, Table 1, Figs. 13–16)");
    doc.paragraph(
        "Every variant's Φ_d2 estimates the bucket force along the known direction φ_R, so its \
         F_buck,x0 and F_buck,y0 errors are cos φ_R and sin φ_R times one magnitude error: their \
         ratio is |cot φ_R| at every instant (tan 30° for 4π/3, which is also what the paper's \
         Table 1 shows), and the x0 and y0 claim ratios are equal.",
    );
    for (i, run) in v.runs.iter().enumerate() {
        let which = if i == 0 { "main run" } else { "second run" };
        doc.heading(3, &format!("φ_R = {} ({which})", fmt_angle(run.phi_r)));
        doc.paragraph(&format!(
            "Table 1 (absolute errors, N) of this run, each model beside the paper's value where the paper \
             has that model (the paper's figures are for its own loader and path, not for this spec). Peak \
             force (max of |F_vehicle,ref| and |F_buck|) {:.1} N.",
            run.peak_force
        ));
        doc.raw(&table1_markdown(&run.table1(), Some(&paper::TABLE1)));
        exact_paragraph(doc, v, run);
        claim_section(doc, run);
        run_figures(doc, run, figures);
    }
}

/// The exact variant's errors: they confirm that the reference and the generated
/// equations describe the same mechanism.
fn exact_paragraph(doc: &mut MarkdownDoc, v: &Validation, run: &DynamicRun) {
    let Some(f) = v.exact.as_deref().and_then(|e| run.variant(e)) else {
        return;
    };
    doc.paragraph(&format!(
        "{} (the spec's exact variant: every body with full inertia, the model of the reference) has \
         error_max {} N (F_vehicle), {} N (F_buck,x0), {} N (F_buck,y0): {:.2e} of the peak force. It \
         confirms that the reference and the generated equations describe the same mechanism; the other \
         models' errors are therefore their modelling simplifications alone.",
        f.label,
        fmt_n(f.stats[0].max),
        fmt_n(f.stats[1].max),
        fmt_n(f.stats[2].max),
        max_error_over_peak(run, &f.name)
    ));
}

/// The claims' verdicts and one table row per comparison.
fn claim_section(doc: &mut MarkdownDoc, run: &DynamicRun) {
    let c = match run.claim_check() {
        Err(why) => {
            doc.paragraph(&format!("**The claims.** None is checked on this run: it {why}."));
            return;
        }
        Ok(c) => c,
    };
    let mut s = format!("**The claims** (avg and max ratio each). {}.", verdicts_text(&c));
    if c.rows.iter().any(|r| !r.meaningful) {
        s.push_str(
            " With this φ_R the x0 component of the added force is identically zero, so every \
             model estimates it exactly (F_buck,x0 = |F_buck| cos φ_R) and its ratios are \
             rounding noise; they are left out of the verdict.",
        );
    }
    doc.paragraph(&s);
    let rows: Vec<Vec<String>> = c
        .rows
        .iter()
        .map(|r| {
            vec![
                r.force.to_string(),
                format!("{} vs {}", r.variant, r.against),
                fmt_ratio(r.ratio_avg),
                fmt_ratio(r.ratio_max),
                format!("≤ {:.0} %", 100.0 * r.limit),
                if r.meaningful {
                    verdict(r.met()).to_string()
                } else {
                    "n/a (component ≡ 0)".to_string()
                },
            ]
        })
        .collect();
    doc.table(
        &["force", "variants", "avg ratio", "max ratio", "claim", "verdict"],
        &rows,
    );
}

fn run_figures(doc: &mut MarkdownDoc, run: &DynamicRun, figures: &[String]) {
    let tag = direction_tag(run.phi_r);
    let has = |prefix: &str| figures.iter().any(|f| *f == format!("{prefix}_{tag}"));
    for (prefix, alt) in [
        ("fig13_driving_forces", "Fig. 13: driving forces (reference)"),
        ("fig14_vehicle_force", "Fig. 14: vehicle driving force"),
        ("fig15_bucket_force_x0", "Fig. 15: bucket force x0"),
        ("fig16_bucket_force_y0", "Fig. 16: bucket force y0"),
    ] {
        if has(prefix) {
            doc.image(alt, &format!("{prefix}_{tag}.png"));
        }
    }
}

fn variants_section(doc: &mut MarkdownDoc, v: &Validation) {
    doc.heading(2, "The variants");
    let rows: Vec<Vec<String>> = v
        .variants
        .iter()
        .map(|vi| {
            let role = if v.exact.as_deref() == Some(vi.name.as_str()) {
                "exact"
            } else {
                ""
            };
            vec![
                format!("`{}`", vi.name),
                vi.label.clone(),
                role.to_string(),
                vi.title.clone(),
            ]
        })
        .collect();
    doc.table(&["variant", "Table 1 name", "role", "assumptions (spec title)"], &rows);
}

fn files_section(doc: &mut MarkdownDoc, v: &Validation, figures: &[String]) {
    doc.heading(2, "Files");
    let mut list: Vec<String> = vec![
        "`motion.csv`: t, drive (s_v, l_lift, l_tilt) with first and second derivatives (`_dot`, \
         `_ddot`), joint angles with rates, Newton iterations, and the main run's reference cylinder \
         forces with φ0 and φ_R: a complete `linkgen estimate --input` log"
            .into(),
        "`tip_path.csv`: planned tip (x, y, attitude), calculated by the reference, errors, and the \
         generated tip at the IK solution"
            .into(),
    ];
    for run in &v.runs {
        list.push(format!(
            "`{}`: φ_R = {:.1}°: applied force, reference F_vehicle/F_lift/F_tilt, and per variant its \
             estimates (F_vehicle, F_buck,x0, F_buck,y0, M_buck3) and errors",
            forces_csv_name(run),
            run.phi_r.to_degrees()
        ));
    }
    list.push("`summary.json`: parameters, error statistics, claim ratios".into());
    if !figures.is_empty() {
        list.push(format!(
            "figures (PNG and SVG): {}",
            figures.iter().map(|f| format!("`{f}`")).collect::<Vec<_>>().join(", ")
        ));
    }
    doc.bullets(&list);
}
