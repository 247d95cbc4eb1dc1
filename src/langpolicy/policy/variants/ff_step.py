"""FF-step ablation (Table 2 row 6): ours with an MLP predicting r_{t+1} for the primitive."""

from __future__ import annotations

import torch

from langpolicy.constants import N_DOF
from langpolicy.policy.config import PolicyConfig
from langpolicy.policy.controller import RecurrentController
from langpolicy.policy.model import TaskPolicy
from langpolicy.policy.outputs import ControlOutputs


class StepController(RecurrentController):
    """Ours' controller without the primitive: the plan is r_{t+1} = f_step([h_t, e]);
    phi_t = f_phi([h_t, e]); delta_phi = f_delta(e)."""

    def __init__(self, task_dim: int, hidden: int, mlp_width: int) -> None:
        super().__init__(N_DOF, task_dim, hidden, mlp_width, "f_step", N_DOF)

    def outputs(self, plan: torch.Tensor, phi: torch.Tensor, delta: torch.Tensor) -> ControlOutputs:
        return ControlOutputs(plan, phi, delta)


class FFStepPolicy(TaskPolicy):
    """The paper: "maintained the attention model but replaced only the motor primitives with
    a feed forward neural network" (and so "lost the ability to generate entire
    trajectories").

    Ours' semantic model and control GRU, f_phi and f_delta; an MLP f_step (3 layers of
    mlp_width, as f_w) gives r_{t+1} in place of H(phi_t + delta_phi) w_t. Loss: ours' alphas
    on L_a, L_t (the next step only: there is no trajectory to compare), L_phi and L_delta;
    L_w has no weights to smooth. Inference keeps ours' monotone phase (phi_t >=
    phi_{t-1} + 0.5 delta_phi), so the stop rule is the same; the ActOutput trajectory is the
    next target alone.

    Training reads every step even where the batch samples loss steps (LOSS_STEPS), as it
    always has: the table rows trained so are kept (Variant revision 2).
    """

    samples_loss_steps = False

    def build_controller(self, config: PolicyConfig) -> StepController:
        return StepController(self.semantic.out_dim, config.controller_hidden, config.mlp_width)
