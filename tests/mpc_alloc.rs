//! "The loop allocates nothing" as a check: a counting global allocator
//! counts the heap allocations made on this thread inside
//! `DnmpcController::solve_into` during the paper scenario's closed loop (nominal plant,
//! sequential flow, plans exchanged), with the workspaces sized once
//! (`DnmpcController::reserve`).
//! - A solve that (re)builds a QP solver's workspace allocates: Clarabel rebuilt for a
//!   new sparsity pattern, or the structured solver's buffers grown for a QP larger than
//!   any before (both reported in `SolveReport::solver_rebuilds`). That is the one
//!   allocating path.
//! - Otherwise swarmpc allocates nothing. The shipped controllers use the structured
//!   solver (`qp_solver = "riccati"`), which allocates nothing once grown; the only
//!   allocations left are inside Clarabel 0.11 when a QP falls back to it:
//!   `IPSolver::solve` resets its "solve" timer, which drops the nested timer maps, so
//!   re-inserting a timer key (`Timers::start_as_current`) allocates a small hash
//!   table, at most once per QP. The check attributes every allocation by its call
//!   stack (ALLOC_TRACE=1 prints the others) and asserts both facts.

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use swarmpc::dynamics::rk4_step;
use swarmpc::mpc::{design_agent, ControllerConfig, DnmpcController, PlanInbox};
use swarmpc::rollout::ideal_local_view;

struct Counting;

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    /// (allocations in Clarabel's timer map, all other allocations).
    static COUNT: Cell<(usize, usize)> = const { Cell::new((0, 0)) };
}

fn note() {
    // try_with: the thread-local may be gone while a thread shuts down.
    let _ = COUNTING.try_with(|on| {
        if on.get() {
            on.set(false);
            // Attribute the allocation by its call stack (symbol names; the test binary
            // is not stripped). Slow, but only a few hundred allocations are counted.
            let trace = std::backtrace::Backtrace::force_capture().to_string();
            let timer = trace.contains("clarabel::timers::timers::Timers::start_as_current");
            if std::env::var_os("ALLOC_TRACE").is_some() && !timer {
                eprintln!("ALLOC {trace}");
            }
            let _ = COUNT.try_with(|c| {
                let (a, b) = c.get();
                c.set(if timer { (a + 1, b) } else { (a, b + 1) })
            });
            on.set(true);
        }
    });
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations made by `f` on this thread: (in Clarabel's timer map, elsewhere).
fn count<R>(f: impl FnOnce() -> R) -> (R, (usize, usize)) {
    COUNT.with(|c| c.set((0, 0)));
    COUNTING.with(|on| on.set(true));
    let r = f();
    COUNTING.with(|on| on.set(false));
    (r, COUNT.with(|c| c.get()))
}

#[test]
fn solves_that_reuse_the_qp_solver_allocate_nothing_but_clarabels_timer_map() {
    for path in ["configs/controllers/paper_dnmpc.json", "configs/controllers/paper_dnmpc_authors_code.json"] {
        let cfg = ControllerConfig::from_path(std::path::Path::new(path)).unwrap();
        let scenario = common::paper_scenario(10.0);
        let n_agents = scenario.n_agents();
        let mut controllers: Vec<DnmpcController> = (0..n_agents)
            .map(|i| {
                let design = design_agent(&cfg, &scenario, i).unwrap();
                let mut c = DnmpcController::new(&cfg, scenario.agents[i].dynamics.clone(), design).unwrap();
                c.reserve(n_agents, scenario.obstacles.len());
                c
            })
            .collect();
        let mut outputs: Vec<_> = controllers.iter().map(|c| c.new_output()).collect();
        let mut inboxes = vec![PlanInbox::new(n_agents); n_agents];
        let mut states: Vec<Vec<f64>> = scenario.agents.iter().map(|a| a.initial.clone()).collect();
        let mut seen = vec![vec![false; scenario.obstacles.len()]; n_agents];
        let h = scenario.timing.control_period;
        let order = [2usize, 0, 1];
        let (mut reused, mut rebuilt, mut timer_allocs, mut qps) = (0usize, 0usize, 0usize, 0usize);
        let mut next = vec![0.0; 3];
        for k in 0..100 {
            let t = k as f64 * h;
            let views: Vec<_> =
                (0..n_agents).map(|i| ideal_local_view(&scenario, &states, i, t, &mut seen[i])).collect();
            let mut u = vec![[0.0; 2]; n_agents];
            for &i in &order {
                let (res, (timer, other)) =
                    count(|| controllers[i].solve_into(&views[i], &inboxes[i], &mut outputs[i]));
                res.unwrap();
                let r = &outputs[i].report;
                if r.solver_rebuilds == 0 {
                    reused += 1;
                    assert_eq!(
                        other, 0,
                        "{path}: agent {i} at t = {t:.1}: {other} allocations outside Clarabel's timers"
                    );
                    assert!(timer <= r.scp_iterations, "{path}: agent {i} at t = {t:.1}: {timer} timer allocations");
                    timer_allocs += timer;
                    qps += r.scp_iterations;
                } else {
                    rebuilt += 1;
                }
                u[i].copy_from_slice(&outputs[i].input);
                for (j, inbox) in inboxes.iter_mut().enumerate() {
                    if j != i {
                        inbox.deliver(&outputs[i].plan);
                    }
                }
            }
            for i in 0..n_agents {
                rk4_step(scenario.agents[i].dynamics.as_dyn(), &states[i], &u[i], None, h, &mut next);
                states[i].copy_from_slice(&next);
            }
        }
        println!(
            "{path}: {reused} solves reused the QP solver ({qps} QPs, {timer_allocs} allocations, all in Clarabel's \
             timer map); {rebuilt} rebuilt it"
        );
        // Not vacuous: most solves reuse the solver.
        assert!(reused > 2 * rebuilt, "{path}: {reused} reused, {rebuilt} rebuilt");
    }
}
