//! Reloaded plugin sets, swapped in between steps.
//!
//! Between steps because a component is never replaced under a running
//! call: a reload waits for the step that is running to end, and applies
//! before the next one starts. A refused set is reported and the old one
//! keeps serving. A set that changes the nodes may invalidate the rest of
//! the plan, so the rest is verified again from the observed state; when
//! it no longer verifies it is replanned like any other replan (the open
//! loop ends the run instead). Reloaded adapter components are offered to
//! the planner, which restarts the adapter it plans with on its new version.

use std::ops::ControlFlow;
use std::path::PathBuf;
use std::time::Instant;

use momastage_runtime::plugin::LoadedPlugin;

use super::run::{Running, Turn};
use super::{Event, EventSink, ReloadEvent, Replanner, RunEnd};
use crate::events::Unrecorded;

fn names(v: &[PathBuf]) -> Vec<String> {
    v.iter().map(|p| p.display().to_string()).collect()
}

impl Running<'_, '_> {
    /// Swap in every waiting reload; when the node set changed, check that
    /// the rest of the plan still verifies from here, or replan it.
    pub(super) fn between_steps(&mut self) -> Turn {
        if !self.take_reloads()? || self.remaining.is_empty() {
            return ControlFlow::Continue(());
        }
        let Err(rej) =
            self.ex
                .graph
                .verify_with(&self.state, &self.remaining, &self.verify_after())
        else {
            return ControlFlow::Continue(());
        };
        if !self.ex.options.recover {
            return ControlFlow::Break(RunEnd::Failed(format!(
                "after a reload the plan no longer verifies: {rej}"
            )));
        }
        let context = format!("after a reload the plan no longer verifies ({rej})");
        self.replan(self.state.clone(), Vec::new(), &context)
    }

    /// Swap in every waiting reload; true when the node set changed.
    fn take_reloads(&mut self) -> ControlFlow<RunEnd, bool> {
        let index = self.index;
        let mut changed = false;
        while let Some(event) = self.ex.reloads.as_mut().and_then(|r| r.poll()) {
            match event {
                ReloadEvent::Updated(u) => {
                    if let Err(reason) = self.ex.runner.apply(&u) {
                        self.emit(&Event::ReloadRejected {
                            index,
                            files: names(&u.changed),
                            reason,
                        })?;
                        continue;
                    }
                    self.ex.graph = u.graph.clone();
                    self.planner.set_graph(u.graph.clone());
                    self.emit(&Event::Reloaded {
                        index,
                        files: names(&u.changed),
                        removed: names(&u.removed),
                        added_nodes: u.added_nodes.clone(),
                        removed_nodes: u.removed_nodes.clone(),
                        latency_ms: u.since.map(|t| t.elapsed().as_secs_f64() * 1e3),
                    })?;
                    changed = true;
                    let swapped =
                        swap_adapters(index, &u.adapters, u.since, self.planner, self.sink);
                    self.recorded(swapped)?;
                }
                ReloadEvent::Rejected { files, reason } => {
                    self.emit(&Event::ReloadRejected {
                        index,
                        files: names(&files),
                        reason,
                    })?;
                }
                ReloadEvent::Adapters { plugins } => {
                    let swapped = swap_adapters(index, &plugins, None, self.planner, self.sink);
                    self.recorded(swapped)?;
                }
            }
        }
        ControlFlow::Continue(changed)
    }
}

/// Offer reloaded adapter components to the planner; report the one it
/// swapped in, or why it refused one.
fn swap_adapters(
    index: usize,
    plugins: &[LoadedPlugin],
    since: Option<Instant>,
    planner: &mut dyn Replanner,
    sink: &mut dyn EventSink,
) -> Result<(), Unrecorded> {
    for p in plugins {
        match planner.set_adapter(p) {
            Ok(true) => sink.event(&Event::AdapterReloaded {
                index,
                file: p.file.display().to_string(),
                plugin: p.info.name.clone(),
                version: p.info.version.clone(),
                latency_ms: since.map(|t| t.elapsed().as_secs_f64() * 1e3),
            })?,
            Ok(false) => {}
            Err(reason) => sink.event(&Event::ReloadRejected {
                index,
                files: vec![p.file.display().to_string()],
                reason,
            })?,
        }
    }
    Ok(())
}
