//! Recorded model exchanges: a run against a real model can write every
//! request's prompt and the model's answer to a cassette, and a later run
//! can replay the cassette instead of calling the model, offline, with
//! the same replies, tokens and latencies — so a published result can be
//! reproduced and re-scored without paying for the model again.
//!
//! A cassette is a JSON Lines file: a header (the adapter and model it was
//! recorded with), then one exchange per model call in the order they were
//! made (`plan`, `check`, `decompose`). Each exchange is written and
//! flushed as its call returns, so a cassette of an interrupted run holds
//! every call made before the interruption.
//!
//! Replay is strict: each request must carry exactly the prompt recorded
//! for it, in order. The first request that differs (another kind, another
//! prompt, or one past the end) is answered with a refusal naming the
//! exchange and the first differing line, and [`Replaying::mismatch`] keeps
//! it, so the run ends with nothing planned from a reply to another
//! question.

use std::collections::VecDeque;
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;

use momastage_runtime::adapter::contract::{
    AdapterError, CheckRequest, DecomposeRequest, Decomposition, PlanRequest, Prompt, Proposal,
    Usage, Verdict,
};
use momastage_runtime::adapter::{AdapterInfo, Call};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::planner::Model;

/// What a run does with model calls and a cassette.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Cassette {
    /// Call the model and write every exchange to the file (created or
    /// truncated).
    Record(PathBuf),
    /// Answer every request from the file; the model is not called.
    Replay(PathBuf),
}

/// The first line of a cassette.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
struct Header {
    cassette: u32,
    adapter: String,
    version: String,
    accepts_images: bool,
    wants_full_graph: bool,
}

const FORMAT: u32 = 1;

/// One model call as recorded.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Exchange {
    kind: Kind,
    /// System and user prompt, as sent.
    prompt: String,
    answer: Answer,
    latency_ms: f64,
    usage: Option<Usage>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
enum Kind {
    Plan,
    Check,
    Decompose,
}

impl Kind {
    fn as_str(self) -> &'static str {
        match self {
            Kind::Plan => "plan",
            Kind::Check => "check",
            Kind::Decompose => "decompose",
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
enum Answer {
    Proposal(Proposal),
    Verdict(Verdict),
    Decomposition(Decomposition),
    Error(AdapterError),
}

fn prompt_text(p: &Prompt) -> String {
    format!("{}\n\n{}", p.system, p.user)
}

/// A model whose every exchange is written to a cassette.
pub struct Recording<M> {
    inner: M,
    path: PathBuf,
    out: std::io::BufWriter<std::fs::File>,
    /// The first write that failed: the cassette is incomplete.
    failed: Option<String>,
}

impl<M> std::fmt::Debug for Recording<M> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recording")
            .field("path", &self.path)
            .finish_non_exhaustive()
    }
}

impl<M: Model> Recording<M> {
    /// Record `inner`'s exchanges to `path`.
    ///
    /// # Errors
    /// The file cannot be created or written.
    pub fn create(inner: M, path: &Path) -> Result<Recording<M>> {
        let io = |source| Error::Cassette {
            path: path.to_owned(),
            what: "cannot be written".into(),
            source: Some(source),
        };
        if let Some(dir) = path.parent()
            && !dir.as_os_str().is_empty()
        {
            std::fs::create_dir_all(dir).map_err(io)?;
        }
        let file = std::fs::File::create(path).map_err(io)?;
        let mut rec = Recording {
            inner,
            path: path.to_owned(),
            out: std::io::BufWriter::new(file),
            failed: None,
        };
        let info = rec.inner.info();
        let header = Header {
            cassette: FORMAT,
            adapter: info.name.clone(),
            version: info.version.clone(),
            accepts_images: info.accepts_images,
            wants_full_graph: info.wants_full_graph,
        };
        rec.line(&header);
        match rec.failed.take() {
            Some(why) => Err(Error::Cassette {
                path: path.to_owned(),
                what: why,
                source: None,
            }),
            None => Ok(rec),
        }
    }

    /// Why the cassette is incomplete, when a write failed.
    #[must_use]
    pub fn failed(&self) -> Option<&str> {
        self.failed.as_deref()
    }

    fn line(&mut self, value: &impl Serialize) {
        if self.failed.is_some() {
            return;
        }
        let written = serde_json::to_string(value)
            .map_err(|e| e.to_string())
            .and_then(|text| {
                writeln!(self.out, "{text}")
                    .and_then(|()| self.out.flush())
                    .map_err(|e| e.to_string())
            });
        if let Err(e) = written {
            tracing::error!(cassette = %self.path.display(), error = %e, "the cassette is incomplete");
            self.failed = Some(format!("cannot be written: {e}"));
        }
    }

    fn keep<T: Clone>(
        &mut self,
        kind: Kind,
        prompt: &Prompt,
        call: &momastage_runtime::Result<Call<T>>,
        answer: impl Fn(T) -> Answer,
    ) {
        // A call that never reached the adapter's answer (a trap) is not
        // an exchange: a replay makes the same request again.
        let Ok(call) = call else { return };
        let exchange = Exchange {
            kind,
            prompt: prompt_text(prompt),
            answer: match &call.result {
                Ok(v) => answer(v.clone()),
                Err(e) => Answer::Error(e.clone()),
            },
            latency_ms: call.latency.as_secs_f64() * 1e3,
            usage: call.usage,
        };
        self.line(&exchange);
    }
}

impl<M: Model> Model for Recording<M> {
    fn info(&self) -> &AdapterInfo {
        self.inner.info()
    }

    fn plan(&mut self, request: &PlanRequest) -> momastage_runtime::Result<Call<Proposal>> {
        let call = self.inner.plan(request);
        self.keep(Kind::Plan, &request.prompt, &call, Answer::Proposal);
        call
    }

    fn check(&mut self, request: &CheckRequest) -> momastage_runtime::Result<Call<Verdict>> {
        let call = self.inner.check(request);
        self.keep(Kind::Check, &request.prompt, &call, Answer::Verdict);
        call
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
        let call = self.inner.decompose(request);
        self.keep(
            Kind::Decompose,
            &request.prompt,
            &call,
            Answer::Decomposition,
        );
        call
    }
}

/// Answers every request from a cassette, in order; calls no model.
#[derive(Debug)]
pub struct Replaying {
    info: AdapterInfo,
    path: PathBuf,
    exchanges: VecDeque<Exchange>,
    /// Exchanges answered so far.
    served: usize,
    mismatch: Arc<Mutex<Option<String>>>,
}

impl Replaying {
    /// Read the cassette at `path`.
    ///
    /// # Errors
    /// The file cannot be read, or a line of it is not a cassette's (the
    /// error names the line).
    pub fn open(path: &Path) -> Result<Replaying> {
        let bad = |what: String| Error::Cassette {
            path: path.to_owned(),
            what,
            source: None,
        };
        let file = std::fs::File::open(path).map_err(|source| Error::Cassette {
            path: path.to_owned(),
            what: "cannot be read".into(),
            source: Some(source),
        })?;
        let mut lines = std::io::BufReader::new(file).lines();
        let first = lines
            .next()
            .ok_or_else(|| bad("is empty: no header".into()))?
            .map_err(|e| bad(format!("line 1: {e}")))?;
        let header: Header = serde_json::from_str(&first)
            .map_err(|e| bad(format!("line 1 is not a cassette header: {e}")))?;
        if header.cassette != FORMAT {
            return Err(bad(format!(
                "is of cassette format {}, this host reads {FORMAT}",
                header.cassette
            )));
        }
        let mut exchanges = VecDeque::new();
        for (i, line) in lines.enumerate() {
            let n = i + 2;
            let line = line.map_err(|e| bad(format!("line {n}: {e}")))?;
            if line.trim().is_empty() {
                continue;
            }
            let exchange: Exchange = serde_json::from_str(&line)
                .map_err(|e| bad(format!("line {n} is not an exchange: {e}")))?;
            exchanges.push_back(exchange);
        }
        Ok(Replaying {
            info: AdapterInfo {
                name: header.adapter,
                version: header.version,
                description: format!("replay of {}", path.display()),
                accepts_images: header.accepts_images,
                wants_full_graph: header.wants_full_graph,
            },
            path: path.to_owned(),
            exchanges,
            served: 0,
            mismatch: Arc::default(),
        })
    }

    /// Exchanges not yet replayed.
    #[must_use]
    pub fn remaining(&self) -> usize {
        self.exchanges.len()
    }

    /// A handle on the first mismatch, which stays readable after the
    /// replaying model has been handed to a run.
    #[must_use]
    pub fn mismatch(&self) -> Arc<Mutex<Option<String>>> {
        self.mismatch.clone()
    }

    /// The next exchange if it answers a `kind` request with `prompt`;
    /// otherwise the mismatch, also kept in [`Replaying::mismatch`].
    fn next(&mut self, kind: Kind, prompt: &Prompt) -> std::result::Result<Exchange, String> {
        let number = self.served + 1;
        let asked = prompt_text(prompt);
        let why = match self.exchanges.front() {
            None => Some(format!(
                "the run asks for a {} (request {number}) but the cassette ends after {} \
                 exchanges",
                kind.as_str(),
                self.served
            )),
            Some(e) if e.kind != kind => Some(format!(
                "request {number} is a {}, the cassette recorded a {}",
                kind.as_str(),
                e.kind.as_str()
            )),
            Some(e) if e.prompt != asked => Some(format!(
                "request {number} ({}) has another prompt than recorded: {}",
                kind.as_str(),
                first_difference(&e.prompt, &asked)
            )),
            Some(_) => None,
        };
        if let Some(why) = why {
            let why = format!("cassette {}: {why}", self.path.display());
            let mut m = self.mismatch.lock().unwrap_or_else(PoisonError::into_inner);
            m.get_or_insert_with(|| why.clone());
            return Err(why);
        }
        self.served += 1;
        self.exchanges
            .pop_front()
            .ok_or_else(|| "the cassette ended".to_owned())
    }

    fn answer<T>(
        &mut self,
        kind: Kind,
        prompt: &Prompt,
        take: impl Fn(Answer) -> Option<T>,
    ) -> Call<T> {
        let (result, latency, usage) = match self.next(kind, prompt) {
            Err(why) => (Err(AdapterError::Refused(why)), Duration::ZERO, None),
            Ok(e) => {
                let latency = Duration::from_secs_f64(e.latency_ms.max(0.0) / 1e3);
                let result = match e.answer {
                    Answer::Error(err) => Err(err),
                    a => take(a).ok_or_else(|| {
                        AdapterError::Refused(format!(
                            "cassette {}: exchange {} holds no {} answer",
                            self.path.display(),
                            self.served,
                            kind.as_str()
                        ))
                    }),
                };
                (result, latency, e.usage)
            }
        };
        Call {
            result,
            latency,
            usage,
            logs: Vec::new(),
            http: Vec::new(),
        }
    }
}

/// Where two prompts first differ, in words.
fn first_difference(recorded: &str, asked: &str) -> String {
    let mut r = recorded.lines();
    let mut a = asked.lines();
    let mut n = 1;
    loop {
        match (r.next(), a.next()) {
            (Some(x), Some(y)) if x == y => n += 1,
            (x, y) => {
                return format!(
                    "line {n} was {:?}, is now {:?}",
                    x.unwrap_or("<end>"),
                    y.unwrap_or("<end>")
                );
            }
        }
    }
}

impl Model for Replaying {
    fn info(&self) -> &AdapterInfo {
        &self.info
    }

    fn plan(&mut self, request: &PlanRequest) -> momastage_runtime::Result<Call<Proposal>> {
        Ok(self.answer(Kind::Plan, &request.prompt, |a| match a {
            Answer::Proposal(p) => Some(p),
            _ => None,
        }))
    }

    fn check(&mut self, request: &CheckRequest) -> momastage_runtime::Result<Call<Verdict>> {
        Ok(self.answer(Kind::Check, &request.prompt, |a| match a {
            Answer::Verdict(v) => Some(v),
            _ => None,
        }))
    }

    fn can_decompose(&self) -> bool {
        self.exchanges.iter().any(|e| e.kind == Kind::Decompose)
    }

    fn decompose(
        &mut self,
        request: &DecomposeRequest,
    ) -> momastage_runtime::Result<Call<Decomposition>> {
        Ok(self.answer(Kind::Decompose, &request.prompt, |a| match a {
            Answer::Decomposition(d) => Some(d),
            _ => None,
        }))
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, reason = "tests fail loudly")]
mod tests {
    use super::*;

    /// A model that answers plans with `pick` and records nothing else.
    struct Scripted(AdapterInfo, u32);

    impl Model for Scripted {
        fn info(&self) -> &AdapterInfo {
            &self.0
        }
        fn plan(&mut self, _: &PlanRequest) -> momastage_runtime::Result<Call<Proposal>> {
            self.1 += 1;
            Ok(Call {
                result: if self.1 == 1 {
                    Err(AdapterError::RateLimited(Some(2)))
                } else {
                    Ok(Proposal {
                        steps: vec![momastage_runtime::adapter::contract::PlanStep {
                            node: "pick".into(),
                            args: Vec::new(),
                        }],
                        usage: Usage {
                            prompt_tokens: 10,
                            completion_tokens: 2,
                            reasoning_tokens: Some(1),
                            total_tokens: 12,
                        },
                        reply: "{\"steps\":[\"pick\"]}".into(),
                        model: "m".into(),
                    })
                },
                latency: Duration::from_millis(250),
                usage: None,
                logs: Vec::new(),
                http: Vec::new(),
            })
        }
        fn check(&mut self, _: &CheckRequest) -> momastage_runtime::Result<Call<Verdict>> {
            Err(momastage_runtime::Error::Config("no checks".into()))
        }
    }

    fn request(user: &str) -> PlanRequest {
        let scene = crate::executor::tests::fakes::scene();
        let graph = crate::executor::tests::fakes::graph(&scene);
        let vocabulary = scene.vocabulary().unwrap();
        let mut r = crate::prompt::plan_request(&crate::prompt::PlanContext {
            graph: &graph,
            vocabulary: Some(&vocabulary),
            form: momastage_runtime::adapter::contract::GraphForm::Topology,
            instruction: "put the cup on the counter",
            goals: &[],
            state: &scene.initial_state().unwrap(),
            rejected: &[],
            repair: false,
            images: &[],
            scene_graph: None,
            profile: crate::prompt::PromptProfile::Paper,
            oracle: false,
        });
        r.prompt.user = user.to_owned();
        r
    }

    fn info() -> AdapterInfo {
        AdapterInfo {
            name: "scripted".into(),
            version: "1.0.0".into(),
            description: String::new(),
            accepts_images: false,
            wants_full_graph: false,
        }
    }

    #[test]
    fn a_recorded_exchange_replays_with_its_answer_tokens_and_latency() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("run.cassette.jsonl");
        let mut rec = Recording::create(Scripted(info(), 0), &path).unwrap();
        let first = rec.plan(&request("plan it")).unwrap();
        let second = rec.plan(&request("plan it again")).unwrap();
        assert!(rec.failed().is_none());
        drop(rec);

        let mut replay = Replaying::open(&path).unwrap();
        assert_eq!(replay.info().name, "scripted");
        assert_eq!(replay.remaining(), 2);
        let a = replay.plan(&request("plan it")).unwrap();
        assert_eq!(a.result, first.result);
        assert_eq!(a.latency, Duration::from_millis(250));
        let b = replay.plan(&request("plan it again")).unwrap();
        assert_eq!(b.result, second.result);
        assert!(replay.mismatch().lock().unwrap().is_none());
        // One request more than was recorded.
        let c = replay.plan(&request("plan it again")).unwrap();
        let Err(AdapterError::Refused(why)) = c.result else {
            panic!("{:?}", c.result)
        };
        assert!(why.contains("ends after 2 exchanges"), "{why}");
        assert!(replay.mismatch().lock().unwrap().is_some());
    }

    #[test]
    fn a_request_with_another_prompt_is_refused_naming_the_first_difference() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.jsonl");
        let mut rec = Recording::create(Scripted(info(), 1), &path).unwrap();
        let _ = rec
            .plan(&request("Instruction: fetch the cup\nthen stop"))
            .unwrap();
        drop(rec);
        let mut replay = Replaying::open(&path).unwrap();
        let call = replay
            .plan(&request("Instruction: fetch the bowl\nthen stop"))
            .unwrap();
        let Err(AdapterError::Refused(why)) = call.result else {
            panic!("{:?}", call.result)
        };
        assert!(why.contains("request 1 (plan) has another prompt"), "{why}");
        assert!(
            why.contains(
                "was \"Instruction: fetch the cup\", is now \"Instruction: fetch the bowl\""
            ),
            "{why}"
        );
        let kept = replay.mismatch().lock().unwrap().clone().unwrap();
        assert_eq!(kept, why);
    }

    #[test]
    fn a_file_that_is_no_cassette_is_refused_naming_the_line() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.jsonl");
        std::fs::write(
            &path,
            "{\"cassette\":1,\"adapter\":\"a\",\"version\":\"1\",\"accepts_images\":false,\
             \"wants_full_graph\":false}\n{\"kind\":\"plan\"}\n",
        )
        .unwrap();
        let err = Replaying::open(&path).unwrap_err().to_string();
        assert!(err.contains("line 2 is not an exchange"), "{err}");
        assert!(err.contains("c.jsonl"), "{err}");
        std::fs::write(&path, "hello\n").unwrap();
        let err = Replaying::open(&path).unwrap_err().to_string();
        assert!(err.contains("line 1 is not a cassette header"), "{err}");
    }
}
