"""A module that does nothing but take part in the lockstep: for barrier benchmarks."""

from atlas_core.module import Module, StepResult


class NullModule(Module):
    role = ""

    def step(self, t_ns, inbox, due):
        return StepResult()
