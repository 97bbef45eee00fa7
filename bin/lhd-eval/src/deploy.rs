//! A run's own detector configuration: the variants built again over the overrides a suite gives
//! that run (`[detectors]`, [`crate::suite::detector_sets`]), for a run whose world has a machine
//! the shipped description does not (a second LiDAR), as a deployment would configure it.

use std::borrow::Cow;
use std::collections::BTreeMap;

use anyhow::{Context, Result};

use crate::config::{Overrides, Sources};
use crate::engine::Variant;

/// The runs' detector overrides by run name.
pub type Deployments = BTreeMap<String, Overrides>;

/// `run`'s overrides first, then the variant's own: a variant still changes what it compares.
fn under(run: &Overrides, own: &Overrides) -> Overrides {
    let cat = |a: &[String], b: &[String]| a.iter().chain(b).cloned().collect();
    Overrides {
        sim: own.sim.clone(),
        machine: cat(&run.machine, &own.machine),
        tunnel: cat(&run.tunnel, &own.tunnel),
        truck: cat(&run.truck, &own.truck),
    }
}

/// The variants run `name` is judged by: `variants` themselves, or built again over the run's
/// overrides when `deployed` has some for it.
pub fn variants_for<'a>(
    name: &str,
    variants: &'a [Variant],
    deployed: &Deployments,
    src: &Sources,
) -> Result<Cow<'a, [Variant]>> {
    let Some(run) = deployed.get(name) else {
        return Ok(Cow::Borrowed(variants));
    };
    variants
        .iter()
        .map(|v| {
            Variant::build(&v.name, &v.detectors, &under(run, &v.overrides), src)
                .with_context(|| format!("run {name}: variant {} with its [detectors]", v.name))
        })
        .collect::<Result<Vec<_>>>()
        .map(Cow::Owned)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_runs_overrides_come_before_the_variants() {
        let run = Overrides::parse(&[
            "machine:lidars=[]".into(),
            "tunnel:channels.points=[\"A\", \"B\"]".into(),
        ])
        .unwrap();
        let own = Overrides::parse(&["machine:truck.model=naive".into()]).unwrap();
        let o = under(&run, &own);
        assert_eq!(o.machine, ["lidars=[]", "truck.model=naive"]);
        assert_eq!(o.tunnel, ["channels.points=[\"A\", \"B\"]"]);
        assert!(o.sim.is_empty() && o.truck.is_empty());
    }
}
