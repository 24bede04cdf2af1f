// The `grasp-check` skill component, written in JavaScript.
//
// It serves one action node per gripper the scene enables,
// `<g>-arm-check-grasp`: read the
// gripper and succeed when it holds something (wider than closed empty,
// with gripping effort), fail with `grasp-missed` when it is empty. It
// moves nothing; the planner uses it to confirm a grasp that ego-state
// monitoring left in doubt. A scene enables the example with its plugin
// setting `[plugins.grasp-check] grippers = "left, right"`; without it the
// component serves nothing (so the bundled kitchen keeps its published
// graph).
//
// Built with jco and componentize-js against the platform's WIT (`wit/`,
// world `momastage:platform/skill@0.1.0`); `cargo xtask build` does it.
// The cases in `cases.toml` run it against the host's mock robot:
// `momastage-host test plugins/grasp-check.wasm plugins/skills-js/grasp-check/cases.toml`.

import { state } from "momastage:platform/gripper@0.1.0";
import { log } from "momastage:platform/log@0.1.0";

// Closed on nothing, a gripper reads at most this wide, metres.
const EMPTY_WIDTH = 0.004;
// Below this effort the jaws are not gripping anything, newtons.
const GRIP_EFFORT = 0.3;
const SUFFIX = "-arm-check-grasp";

function node(gripper) {
  return {
    id: `${gripper}${SUFFIX}`,
    kind: "action",
    description: `check that the ${gripper} gripper holds something`,
    parameters: [],
    precondition: {
      region: { tag: "any" },
      grippers: [{ gripper, condition: { tag: "holding-any" } }],
      flags: [],
      objectsHere: [],
    },
    delta: { region: undefined, grippers: [], flags: [] },
    timeBudgetMs: 2000,
    successors: undefined,
  };
}

function err(kind, message, observed) {
  return { tag: "err", val: { kind, message, observed } };
}

// A capability error as a failure of the matching kind. Imports that
// return a `result` throw its error as a `ComponentError` whose `payload`
// is the `capability-error` variant: `{ tag: "fault", val: "…" }`.
function failure(err, doing) {
  const e = err && err.payload !== undefined ? err.payload : err;
  const kinds = {
    timeout: "timeout",
    "force-limit": "force-limit",
    cancelled: "cancelled",
    refused: "blocked",
  };
  const kind = (e && kinds[e.tag]) || "other";
  const detail = e && e.val !== undefined ? `${e.tag}: ${e.val}` : (e && e.tag) || String(err);
  return { kind, message: `${doing}: ${detail}`, observed: [] };
}

function measurements(gripper, r) {
  return [
    { name: `${gripper}-gripper-width`, value: r.width, unit: "m" },
    { name: `${gripper}-gripper-effort`, value: r.effort, unit: "N" },
  ];
}

export const skillPlugin = {
  // `describe` returns `result<description, string>` directly: return the
  // description, throw the error message.
  describe(scene) {
    const setting = scene.settings.find((s) => s.key === "grippers");
    const grippers = (setting ? setting.value : "")
      .split(",")
      .map((g) => g.trim())
      .filter((g) => g.length > 0);
    const unknown = grippers.filter((g) => !scene.grippers.includes(g));
    if (unknown.length > 0) {
      throw `grippers: ${unknown.join(", ")} not a gripper of the embodiment`;
    }
    return {
      plugin: {
        name: "momastage-skill-grasp-check",
        version: "0.1.0",
        description: "Confirm a grasp from the gripper's width and effort (an example skill written in JavaScript)",
      },
      nodes: grippers.map(node),
    };
  },

  // `execute` returns `skill-outcome`, a named `result` type, as a tagged
  // value: `{ tag: "ok", val: report }` or `{ tag: "err", val: failure }`.
  // A thrown exception here is a trap.
  execute(id, _args) {
    if (!id.endsWith(SUFFIX)) {
      return err("other", `${id} is not a grasp check`, []);
    }
    const gripper = id.slice(0, -SUFFIX.length);
    let r;
    try {
      r = state(gripper);
    } catch (e) {
      return { tag: "err", val: failure(e, `reading the ${gripper} gripper`) };
    }
    const observed = measurements(gripper, r);
    if (r.width > EMPTY_WIDTH && r.effort > GRIP_EFFORT) {
      log("info", `${id}: holding, ${r.width.toFixed(3)} m at ${r.effort.toFixed(2)} N`);
      return {
        tag: "ok",
        val: { message: `${gripper} gripper holds an object ${r.width.toFixed(3)} m wide`, observed },
      };
    }
    return err(
      "grasp-missed",
      `${gripper} gripper is empty: ${r.width.toFixed(3)} m, ${r.effort.toFixed(2)} N`,
      observed,
    );
  },
};
