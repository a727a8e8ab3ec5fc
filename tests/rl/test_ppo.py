"""SkoopPPO against rsl-rl-lib's PPO, where it copies behaviour instead of
extending it (issue 17: pin what is copied so a rsl-rl-lib change is seen)."""

import hashlib
import inspect
import io
import tokenize

import torch
from rsl_rl.algorithms import PPO

from skoop.rl.ppo import ACTION, SkoopPPO
from skoop.rl.train import build
from tests.rl.test_train import tiny

#: sha256 of rsl-rl-lib 6.1's PPO.act without comments or layout; SkoopPPO.act
#: repeats its steps for Koopman variants, with the sampled action written into
#: the observations between the actor's and the critic's calls
PPO_ACT_SHA256 = "091c381c1c2e4275658bcff786a59210deded29e28e5787d4622d11bbb4fd97d"


def code_tokens(function) -> str:
    """The function's code as its tokens: comments, the docstring and layout left out."""
    source = inspect.getsource(function)
    layout = {tokenize.COMMENT, tokenize.NL, tokenize.NEWLINE, tokenize.INDENT, tokenize.DEDENT}
    kept: list[str] = []
    header = "open"  # "open" until the def line's closing colon, then "body"
    for t in tokenize.generate_tokens(io.StringIO(source).readline):
        if t.type in layout:
            continue
        if header == "body":
            header = "done"
            if t.type == tokenize.STRING:  # the docstring, the body's first statement
                continue
        if header == "open" and t.string == ":" and kept.count("(") == kept.count(")"):
            header = "body"
        kept.append(t.string)
    return " ".join(kept)


def test_ppo_act_is_the_one_skoop_ppo_act_follows():
    digest = hashlib.sha256(code_tokens(PPO.act).encode()).hexdigest()
    assert digest == PPO_ACT_SHA256, (
        f"rsl-rl-lib's PPO.act changed (sha256 {digest}): bring SkoopPPO.act's Koopman path in line "
        "with it, then record the new digest here"
    )


def transition_fields(alg) -> set[str]:
    return {k for k, v in vars(alg.transition).items() if v is not None}


def test_skoop_act_fills_the_transition_as_ppo_act_does(tmp_path):
    ppo = build(tiny("stand-dance", "ppo"), tmp_path / "ppo")
    skoop = build(tiny("stand-dance", "skoop"), tmp_path / "skoop")
    with torch.inference_mode():
        ppo.alg.act(ppo.env.get_observations())
        obs = skoop.env.get_observations()
        actions = skoop.alg.act(obs)
    assert type(skoop.alg).act is not PPO.act and isinstance(skoop.alg, SkoopPPO)
    assert transition_fields(skoop.alg) == transition_fields(ppo.alg)
    torch.testing.assert_close(obs[ACTION], actions)  # the critic's predicted latent saw the sampled action
    log_prob = skoop.alg.actor.get_output_log_prob(actions)
    torch.testing.assert_close(skoop.alg.transition.actions_log_prob, log_prob)
