//! Checkpoints of a bending run's load path: the converged state at a pressure point, written
//! after each point, so a run of hours (the level-2 module) resumes where it stopped instead
//! of loading from zero again.

use super::bending::{BendingOptions, BendingPoint};
use super::error::EelError;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The converged state of [`simulate_bending`](super::simulate_bending) at one pressure point,
/// with everything that decides which problem it solves (checked on resume), as JSON.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BendingCheckpoint {
    /// The pressure point reached (Pa).
    pub pressure_pa: f64,
    /// The increment load stepping would try next (Pa), so a resumed run steps as the
    /// uninterrupted one would have.
    pub next_increment_pa: Option<f64>,
    /// The free displacements there (m).
    pub u: Vec<f64>,
    /// The curve up to here: `[pressure (Pa), angle (rad), work (J)]` per point, so a resumed
    /// run reports the whole curve.
    pub points: Vec<[f64; 3]>,
    /// The volume-weighted bending angle (rad) per point (absent in older checkpoints).
    #[serde(default)]
    pub angles_volume_weighted_rad: Vec<f64>,
    /// Mesh refinement level.
    pub refine: usize,
    /// Elements per block edge when they replace the level's (absent in older checkpoints).
    #[serde(default)]
    pub divisions: Option<usize>,
    /// Element technology (as `--element` spells it).
    pub element: String,
    /// The contact fill is meshed.
    pub contact: bool,
    /// Push–pull loading.
    pub push_pull: bool,
    /// Target height H* (m).
    pub height_m: f64,
    /// Width deltas (m).
    pub width_deltas_m: [f64; 4],
    /// The soft material's name and parameters.
    pub soft: (String, Vec<f64>),
    /// The stiff material's name and parameters.
    pub stiff: (String, Vec<f64>),
}

impl BendingCheckpoint {
    /// The checkpoint of a run with `options` after the pressure points `points`.
    pub(crate) fn new(
        options: &BendingOptions,
        points: &[BendingPoint],
        next_increment_pa: Option<f64>,
        u: Vec<f64>,
    ) -> Self {
        BendingCheckpoint {
            pressure_pa: points.last().map_or(0.0, |p| p.pressure_pa),
            next_increment_pa,
            u,
            points: points.iter().map(|p| [p.pressure_pa, p.angle_rad, p.work_j]).collect(),
            angles_volume_weighted_rad: points.iter().map(|p| p.angle_volume_weighted_rad).collect(),
            refine: options.refine,
            divisions: options.divisions,
            element: options.element.to_string(),
            contact: options.contact,
            push_pull: options.push_pull,
            height_m: options.height_m,
            width_deltas_m: options.width_deltas_m,
            soft: (options.soft.0.name().to_string(), options.soft.1.clone()),
            stiff: (options.stiff.0.name().to_string(), options.stiff.1.clone()),
        }
    }

    /// Reads a checkpoint written by [`write`](Self::write).
    ///
    /// # Errors
    /// [`EelError::Checkpoint`] naming the file when it cannot be read or parsed.
    pub fn read(path: &Path) -> Result<Self, EelError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| EelError::Checkpoint(format!("{}: cannot read: {e}", path.display())))?;
        serde_json::from_str(&text).map_err(|e| EelError::Checkpoint(format!("{}: {e}", path.display())))
    }

    /// Writes the checkpoint to `path` through a temporary file in the same directory, so an
    /// interrupted write leaves the previous checkpoint whole.
    ///
    /// # Errors
    /// [`EelError::Checkpoint`] naming the file when it cannot be written.
    pub fn write(&self, path: &Path) -> Result<(), EelError> {
        let fail = |e: std::io::Error| EelError::Checkpoint(format!("{}: cannot write: {e}", path.display()));
        let text = serde_json::to_string(self).map_err(|e| EelError::Checkpoint(format!("{}: {e}", path.display())))?;
        let mut temporary = path.as_os_str().to_owned();
        temporary.push(".partial");
        std::fs::write(&temporary, text).map_err(fail)?;
        std::fs::rename(&temporary, path).map_err(fail)
    }

    /// Checks that the checkpoint belongs to the problem and pressure points `options`
    /// describes, with `n_free` unknowns; returns the index of the first pressure point after
    /// it, where the resumed path continues.
    ///
    /// # Errors
    /// [`EelError::Checkpoint`] naming the first setting that differs.
    pub(crate) fn check_matches(&self, options: &BendingOptions, n_free: usize) -> Result<usize, EelError> {
        let run = BendingCheckpoint::new(options, &[], None, Vec::new());
        let differs = |what: &str, saved: String, given: String| {
            Err(EelError::Checkpoint(format!(
                "the checkpoint at {:.4} kPa is of another problem: {what} is {saved} there, {given} here",
                self.pressure_pa / 1e3
            )))
        };
        // The mesh is decided by its divisions per block edge (a level `L` has `2^L`).
        // (A level read from a file may be absurd: it must not overflow the shift.)
        let divisions = |c: &BendingCheckpoint| {
            c.divisions.unwrap_or_else(|| u32::try_from(c.refine).ok().and_then(|l| 1usize.checked_shl(l)).unwrap_or(0))
        };
        if divisions(self) != divisions(&run) {
            return differs(
                "the mesh (divisions per block edge)",
                divisions(self).to_string(),
                divisions(&run).to_string(),
            );
        }
        if self.element != run.element {
            return differs("the element", self.element.clone(), run.element);
        }
        if self.contact != run.contact {
            return differs("the contact fill", self.contact.to_string(), run.contact.to_string());
        }
        if self.push_pull != run.push_pull {
            return differs("push-pull loading", self.push_pull.to_string(), run.push_pull.to_string());
        }
        if self.height_m.to_bits() != run.height_m.to_bits() || self.width_deltas_m != run.width_deltas_m {
            return differs(
                "the design (height, width deltas)",
                format!("{:?} m, {:?} m", self.height_m, self.width_deltas_m),
                format!("{:?} m, {:?} m", run.height_m, run.width_deltas_m),
            );
        }
        if self.soft != run.soft {
            return differs("the soft material", format!("{:?}", self.soft), format!("{:?}", run.soft));
        }
        if self.stiff != run.stiff {
            return differs("the stiff material", format!("{:?}", self.stiff), format!("{:?}", run.stiff));
        }
        if self.u.len() != n_free {
            return differs("the number of unknowns", self.u.len().to_string(), n_free.to_string());
        }
        if !self.pressure_pa.is_finite() || self.u.iter().any(|v| !v.is_finite()) {
            return Err(EelError::Checkpoint(format!(
                "the checkpoint at {} Pa has a pressure or displacement that is not finite",
                self.pressure_pa
            )));
        }
        // The checkpoint was written at one of the points: the path continues after it.
        let reached =
            options.pressures_pa.iter().position(|p| p.to_bits() == self.pressure_pa.to_bits()).ok_or_else(|| {
                EelError::Checkpoint(format!(
                    "the checkpoint's pressure {:.4} kPa is not one of the pressure points",
                    self.pressure_pa / 1e3
                ))
            })?;
        let given = options.pressures_pa[..=reached].iter().map(|p| p.to_bits());
        if !given.eq(self.points.iter().map(|p| p[0].to_bits())) {
            return Err(EelError::Checkpoint(format!(
                "the checkpoint's pressure points up to {:.4} kPa differ from the ones given",
                self.pressure_pa / 1e3
            )));
        }
        Ok(reached + 1)
    }

    /// The curve up to the checkpoint.
    pub(crate) fn curve(&self) -> Vec<BendingPoint> {
        self.points
            .iter()
            .enumerate()
            .map(|(i, &[pressure_pa, angle_rad, work_j])| BendingPoint {
                pressure_pa,
                angle_rad,
                work_j,
                angle_volume_weighted_rad: self.angles_volume_weighted_rad.get(i).copied().unwrap_or(f64::NAN),
            })
            .collect()
    }
}
