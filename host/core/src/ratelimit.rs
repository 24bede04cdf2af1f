//! Request and token rate limits for a model back end shared by many runs
//! (an evaluation's episodes in flight), so a provider's per-minute limits
//! are kept by the client instead of being met with 429s.
//!
//! A [`Limiter`] is two token buckets refilled continuously: one of
//! requests, one of model tokens, each holding at most one minute's worth.
//! Before a call it waits until a request is available and the token
//! bucket is not in debt by more than the call's estimate (a quarter of the
//! prompt's characters); after the call it settles the estimate against
//! the tokens the back end reports (prompt and completion), so a bucket can
//! go into debt and later calls wait it off. A call that fails is charged
//! the request and what it reported, nothing more.
//!
//! [`RateLimited`] puts a limiter in front of any [`Model`]. Waiting uses a
//! [`Pace`]: the wall clock in production, a scripted one in tests.

use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use momastage_runtime::adapter::{AdapterInfo, Call};
use momastage_runtime::contract::{
    CheckRequest, DecomposeRequest, Decomposition, PlanRequest, Prompt, Proposal, Usage, Verdict,
};

use crate::planner::Model;

/// Per-minute limits; `None` is no limit.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RateLimit {
    pub requests_per_minute: Option<f64>,
    pub tokens_per_minute: Option<f64>,
}

impl RateLimit {
    /// Whether any limit is set.
    #[must_use]
    pub fn is_limited(&self) -> bool {
        self.requests_per_minute.is_some() || self.tokens_per_minute.is_some()
    }

    /// Check that every limit set is a positive, finite number; `what`
    /// names where the limits came from in the error.
    ///
    /// # Errors
    /// The first limit that is zero, negative or not finite.
    pub fn validate(&self, what: &str) -> Result<(), String> {
        for (name, v) in [
            ("requests-per-minute", self.requests_per_minute),
            ("tokens-per-minute", self.tokens_per_minute),
        ] {
            if let Some(v) = v
                && !(v.is_finite() && v > 0.0)
            {
                return Err(format!("{what}: {name} must be a positive number, not {v}"));
            }
        }
        Ok(())
    }
}

/// How a limiter tells time and waits.
pub trait Pace: Send + Sync {
    /// Time since an arbitrary fixed start.
    fn now(&self) -> Duration;
    fn sleep(&self, d: Duration);
}

/// The wall clock.
#[derive(Debug)]
pub struct WallPace(Instant);

impl Default for WallPace {
    fn default() -> Self {
        WallPace(Instant::now())
    }
}

impl Pace for WallPace {
    fn now(&self) -> Duration {
        self.0.elapsed()
    }
    fn sleep(&self, d: Duration) {
        std::thread::sleep(d);
    }
}

#[derive(Debug, Clone, Copy)]
struct Buckets {
    requests: f64,
    tokens: f64,
    at: Duration,
}

/// What a limiter has done, for reports.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LimiterStats {
    /// Calls let through.
    pub calls: u64,
    /// Calls that had to wait.
    pub waited_calls: u64,
    /// Total time spent waiting, over every call.
    pub waited: Duration,
    /// Tokens settled (as reported by the back end).
    pub tokens: u64,
}

/// Token buckets shared by every run that calls one back end.
pub struct Limiter {
    limit: RateLimit,
    pace: Box<dyn Pace>,
    state: Mutex<(Buckets, LimiterStats)>,
}

impl std::fmt::Debug for Limiter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Limiter")
            .field("limit", &self.limit)
            .field("stats", &self.stats())
            .finish_non_exhaustive()
    }
}

/// The estimate charged for `prompt` before its usage is known: its text's
/// tokens in the o200k_base encoding (the GPT-4o family's; other
/// families' counts differ by tens of per cent, which the settlement with
/// the reported usage corrects), or [`momastage_ssg::approx_tokens`] if
/// the encoding cannot be loaded. Images are not counted.
#[must_use]
pub fn estimate_tokens(prompt: &Prompt) -> f64 {
    let count = |text: &str| {
        momastage_ssg::count_tokens(text, momastage_ssg::Encoding::O200kBase)
            .unwrap_or_else(|_| momastage_ssg::approx_tokens(text))
    };
    (count(&prompt.system) + count(&prompt.user)) as f64
}

impl Limiter {
    /// A limiter on the wall clock, its buckets full.
    #[must_use]
    pub fn new(limit: RateLimit) -> Limiter {
        Limiter::with_pace(limit, Box::new(WallPace::default()))
    }

    /// A limiter on `pace`, its buckets full.
    #[must_use]
    pub fn with_pace(limit: RateLimit, pace: Box<dyn Pace>) -> Limiter {
        let at = pace.now();
        Limiter {
            state: Mutex::new((
                Buckets {
                    requests: limit.requests_per_minute.unwrap_or(0.0),
                    tokens: limit.tokens_per_minute.unwrap_or(0.0),
                    at,
                },
                LimiterStats::default(),
            )),
            limit,
            pace,
        }
    }

    #[must_use]
    pub fn limit(&self) -> RateLimit {
        self.limit
    }

    #[must_use]
    pub fn stats(&self) -> LimiterStats {
        self.state.lock().unwrap_or_else(PoisonError::into_inner).1
    }

    fn refill(&self, b: &mut Buckets) {
        let now = self.pace.now();
        let dt = now.saturating_sub(b.at).as_secs_f64() / 60.0;
        b.at = now;
        if let Some(rpm) = self.limit.requests_per_minute {
            b.requests = (b.requests + rpm * dt).min(rpm);
        }
        if let Some(tpm) = self.limit.tokens_per_minute {
            b.tokens = (b.tokens + tpm * dt).min(tpm);
        }
    }

    /// Wait until a call estimated at `estimate` tokens may go, and take
    /// it from the buckets. An estimate above a minute's tokens waits for
    /// a full bucket, never forever.
    pub fn acquire(&self, estimate: f64) {
        let mut waited = Duration::ZERO;
        loop {
            let wait = {
                let mut s = self.state.lock().unwrap_or_else(PoisonError::into_inner);
                let (b, stats) = &mut *s;
                self.refill(b);
                let mut wait: f64 = 0.0;
                if let Some(rpm) = self.limit.requests_per_minute
                    && b.requests < 1.0
                {
                    wait = wait.max((1.0 - b.requests) * 60.0 / rpm);
                }
                let need = self.limit.tokens_per_minute.map(|tpm| estimate.min(tpm));
                if let (Some(tpm), Some(need)) = (self.limit.tokens_per_minute, need)
                    && b.tokens < need
                {
                    wait = wait.max((need - b.tokens) * 60.0 / tpm);
                }
                if wait <= 0.0 {
                    if self.limit.requests_per_minute.is_some() {
                        b.requests -= 1.0;
                    }
                    if self.limit.tokens_per_minute.is_some() {
                        b.tokens -= estimate;
                    }
                    stats.calls += 1;
                    if waited > Duration::ZERO {
                        stats.waited_calls += 1;
                        stats.waited += waited;
                    }
                    return;
                }
                // At least a millisecond, so rounding never spins.
                Duration::from_secs_f64(wait.max(1e-3))
            };
            self.pace.sleep(wait);
            waited += wait;
        }
    }

    /// Settle a call charged `estimate` against what it used.
    pub fn settle(&self, estimate: f64, usage: Option<&Usage>) {
        let used = usage.map_or(0, |u| {
            if u.total_tokens > 0 {
                u.total_tokens
            } else {
                u.prompt_tokens + u.completion_tokens
            }
        });
        let mut s = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        let (b, stats) = &mut *s;
        if self.limit.tokens_per_minute.is_some() {
            b.tokens += estimate - f64::from(used);
        }
        stats.tokens += u64::from(used);
    }
}

/// A [`Limiter`] shared by runs, compared by identity (two options are
/// equal when they share the same limiter).
#[derive(Debug, Clone)]
pub struct SharedLimiter(Arc<Limiter>);

impl SharedLimiter {
    #[must_use]
    pub fn new(limiter: Limiter) -> SharedLimiter {
        SharedLimiter(Arc::new(limiter))
    }

    #[must_use]
    pub fn limiter(&self) -> Arc<Limiter> {
        self.0.clone()
    }
}

impl PartialEq for SharedLimiter {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.0, &other.0)
    }
}

/// A model behind a shared [`Limiter`].
pub struct RateLimited<M> {
    inner: M,
    limiter: Arc<Limiter>,
}

impl<M> std::fmt::Debug for RateLimited<M> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RateLimited")
            .field("limiter", &self.limiter)
            .finish_non_exhaustive()
    }
}

impl<M: Model> RateLimited<M> {
    pub fn new(inner: M, limiter: Arc<Limiter>) -> RateLimited<M> {
        RateLimited { inner, limiter }
    }

    fn call<T>(
        &mut self,
        prompt: &Prompt,
        f: impl FnOnce(&mut M) -> momastage_runtime::Result<Call<T>>,
    ) -> momastage_runtime::Result<Call<T>> {
        let estimate = estimate_tokens(prompt);
        self.limiter.acquire(estimate);
        let call = f(&mut self.inner);
        self.limiter
            .settle(estimate, call.as_ref().ok().and_then(|c| c.usage.as_ref()));
        call
    }
}

impl<M: Model> Model for RateLimited<M> {
    fn info(&self) -> &AdapterInfo {
        self.inner.info()
    }

    fn plan(&mut self, request: &PlanRequest) -> momastage_runtime::Result<Call<Proposal>> {
        self.call(&request.prompt, |m| m.plan(request))
    }

    fn check(&mut self, request: &CheckRequest) -> momastage_runtime::Result<Call<Verdict>> {
        self.call(&request.prompt, |m| m.check(request))
    }

    fn replace(
        &mut self,
        plugin: &momastage_runtime::plugin::LoadedPlugin,
    ) -> momastage_runtime::Result<bool> {
        self.inner.replace(plugin)
    }

    fn can_decompose(&self) -> bool {
        self.inner.can_decompose()
    }

    fn decompose(
        &mut self,
        request: &DecomposeRequest,
    ) -> momastage_runtime::Result<Call<Decomposition>> {
        self.call(&request.prompt, |m| m.decompose(request))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A clock that moves only when slept on, and remembers the sleeps.
    #[derive(Default)]
    struct Scripted(Mutex<(Duration, Vec<Duration>)>);

    impl Pace for Arc<Scripted> {
        fn now(&self) -> Duration {
            self.0.lock().unwrap().0
        }
        fn sleep(&self, d: Duration) {
            let mut s = self.0.lock().unwrap();
            s.0 += d;
            s.1.push(d);
        }
    }

    fn limiter(limit: RateLimit) -> (Limiter, Arc<Scripted>) {
        let clock = Arc::new(Scripted::default());
        (Limiter::with_pace(limit, Box::new(clock.clone())), clock)
    }

    fn usage(total: u32) -> Usage {
        Usage {
            prompt_tokens: total,
            completion_tokens: 0,
            reasoning_tokens: None,
            total_tokens: total,
        }
    }

    #[test]
    fn requests_beyond_a_minutes_worth_wait_for_the_refill() {
        let (l, clock) = limiter(RateLimit {
            requests_per_minute: Some(60.0),
            tokens_per_minute: None,
        });
        for _ in 0..60 {
            l.acquire(0.0);
        }
        assert_eq!(
            clock.now(),
            Duration::ZERO,
            "a full bucket lets 60 through at once"
        );
        l.acquire(0.0);
        l.acquire(0.0);
        // One request a second refills: the 61st and 62nd wait a second each.
        let t = clock.now().as_secs_f64();
        assert!((t - 2.0).abs() < 1e-6, "{t}");
        let stats = l.stats();
        assert_eq!((stats.calls, stats.waited_calls), (62, 2));
    }

    #[test]
    fn the_estimate_is_the_prompt_text_in_o200k_tokens() {
        let prompt = Prompt {
            system: "hello world".into(),
            user: "Put the cup on the table.".into(),
        };
        // o200k_base: "hello", " world" | "Put", " the", " cup", " on",
        // " the", " table", ".".
        assert_eq!(estimate_tokens(&prompt), 9.0);
    }

    #[test]
    fn tokens_used_beyond_the_estimate_are_a_debt_the_next_call_waits_off() {
        let (l, clock) = limiter(RateLimit {
            requests_per_minute: None,
            tokens_per_minute: Some(6000.0),
        });
        l.acquire(100.0);
        // The back end reports 6100: the bucket is 100 in debt.
        l.settle(100.0, Some(&usage(6100)));
        l.acquire(100.0);
        // 200 tokens to refill at 100 a second.
        let t = clock.now().as_secs_f64();
        assert!((t - 2.0).abs() < 1e-6, "{t}");
        assert_eq!(l.stats().tokens, 6100);
    }

    #[test]
    fn an_estimate_larger_than_a_minute_waits_for_a_full_bucket_not_forever() {
        let (l, clock) = limiter(RateLimit {
            requests_per_minute: None,
            tokens_per_minute: Some(600.0),
        });
        l.acquire(600.0);
        l.settle(600.0, Some(&usage(600)));
        l.acquire(10_000.0);
        let t = clock.now().as_secs_f64();
        assert!((t - 60.0).abs() < 1e-6, "{t}");
    }

    #[test]
    fn limits_must_be_positive() {
        let bad = RateLimit {
            requests_per_minute: Some(0.0),
            tokens_per_minute: None,
        };
        let e = bad.validate("protocol x").unwrap_err();
        assert!(
            e.contains("requests-per-minute") && e.contains("protocol x"),
            "{e}"
        );
        assert!(RateLimit::default().validate("x").is_ok());
        assert!(!RateLimit::default().is_limited());
    }
}
