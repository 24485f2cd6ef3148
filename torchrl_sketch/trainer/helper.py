"""One persistent helper thread for the critic's work beside the learner's own: its half of
each minibatch's loss (``loss.critic_thread``, :func:`backward_in_two_threads`), which gives
the same gradients as the single-threaded learner.

Torch's operations release the GIL, so with one intra-op thread (``threads=1``) the helper's
matrix products run on the second core while the main thread does its own. A job's exception
is raised by :meth:`Helper.wait` in the caller's thread.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

import torch

__all__ = ["Helper", "backward_in_two_threads"]


class Helper:
    """Runs one job at a time in a daemon thread: :meth:`submit`, then :meth:`wait`.

    Args:
        name: the thread's name.

    Examples:
        >>> helper = Helper()
        >>> helper.submit(lambda: 2 + 3)
        >>> helper.wait()
        5
        >>> helper.close()
    """

    def __init__(self, name: str = "sketch-helper") -> None:
        self._job: Callable[[], Any] | None = None
        self._result: Any = None
        self._error: BaseException | None = None
        self._start, self._done = threading.Event(), threading.Event()
        self._closed = self._pending = False
        self._threads = torch.get_num_threads()  # intra-op threads: the caller's, not a default
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        torch.set_num_threads(self._threads)
        while True:
            self._start.wait()
            self._start.clear()
            if self._closed:
                return
            try:
                self._result = self._job()
            except BaseException as err:  # handed to the caller at wait()
                self._error = err
            self._job = None
            self._done.set()

    def submit(self, job: Callable[[], Any]) -> None:
        """Starts ``job()`` in the helper thread (one job at a time)."""
        if self._closed:
            raise RuntimeError("this helper is closed")
        if self._pending:
            raise RuntimeError("the helper's previous job has not been waited for")
        self._pending = True
        self._job, self._result, self._error = job, None, None
        self._done.clear()
        self._start.set()

    def wait(self) -> Any:
        """The job's result, once it is done; re-raises its exception."""
        if not self._pending:
            raise RuntimeError("no job was submitted to this helper")
        self._done.wait()
        self._pending = False
        if self._error is not None:
            err, self._error = self._error, None
            raise err
        return self._result

    def close(self) -> None:
        """Stops the thread (after the job in progress)."""
        if not self._closed:
            self._closed = True
            self._start.set()
            self._thread.join()


def backward_in_two_threads(loss, minibatch, helper: Helper):
    """``loss.critic_thread``: the backward of a
    :class:`~torchrl_sketch.objectives.SketchActorCriticLoss` on ``minibatch`` (which holds its
    advantages), the critic's term forward and backward in ``helper`` while the caller's
    thread runs the actor's. The two read disjoint parameters, so each gradient is the one a
    backward of the whole loss gives. Returns the loss's output; a non-finite part has no
    backward (the caller checks the output)."""
    keys = loss.tensor_keys
    # its own TensorDict: the actor's forward writes into ``minibatch`` meanwhile
    cmb = minibatch.select(*loss.critic_network.in_keys, keys.advantage, keys.value_target,
                           keys.force_stop, strict=False)  # fmt: skip

    def critic_part() -> dict:
        terms = loss.critic_terms(cmb)
        if torch.isfinite(terms["loss_critic"]):
            terms["loss_critic"].backward()
        return terms

    helper.submit(critic_part)
    try:
        actor = loss.actor_terms(minibatch)
        part = actor["loss_actor"] + actor["loss_entropy"]
        if torch.isfinite(part):
            part.backward()
    finally:
        critic = helper.wait()
    return loss.merge_terms(actor, critic)
