"""The whole nightly job in one call: ingest → reduce → (identify) → report.

Each stage is the same library function its own command calls
(:func:`mvtest.ingest.ingest_campaign`, :func:`mvtest.reduce.reduce_store`,
:func:`mvtest.report.build_report`); this module only chains them and collects their
summaries. A run that fails to ingest or reduce does not stop the others: the report is
still made from what is good, and the summary says what failed.

With a model config, the wheel is identified from the reduced results after reduce
(:func:`mvtest.identify.identify_from_store`), written to ``STORE/reduced/identified-wheel.toml``
and drawn beside the a-priori model in the report; an identification that cannot be made
(e.g. no 1× response of the modelled configuration) is reported, not a failure.

The identification (~0.9 s on sample_data: one core) runs in a forked child process started
right after reduce, while this process goes on into the report: loading the results and the
model, and building the figures that do not draw the identified model
(:func:`mvtest.report.figures.build_figures` runs the two that do last). The report waits
for the child where it first needs the identified model (a zero-argument callable given as
``build_report(identified_config=...)``), so both cores work where one was idle. The outputs
are the bytes of the serial order (the child writes ``identified-wheel.toml`` whole, through a
temporary name; the report's results hash is taken after it): the child's result, failure
(an :class:`~mvtest.errors.MvtestError`: status ``failed``) or crash (a bug: raised here with
the child's traceback; a killed child: :class:`IdentifyProcessError`) is what the serial step
gives. The fork happens with no lock and no HDF5 file open (ingest and reduce have closed
theirs), and the child is always waited for, also when the report fails first. Without
``fork`` (Windows) or inside a daemonic process (which may not have children) the step runs
before the report, as it always did.
"""

from __future__ import annotations

import multiprocessing as mp
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

#: Identify in a child process beside the report where the platform allows it (tests set it
#: False to run the serial order the outputs are compared with).
OVERLAP_IDENTIFY = True


class IdentifyProcessError(RuntimeError):
    """The identify step's child process crashed (a bug) or died before it reported."""


#: ``progress(stage, detail)``: stage is "ingest", "reduce", "identify" or "report".
StageProgress = Callable[[str, str], None]


@dataclass
class PipelineSummary:
    """What :func:`run_pipeline` did, stage by stage.

    Attributes
    ----------
    ingest, reduce, report : object
        The stages' own summaries (``IngestSummary``, ``ReduceSummary``, ``ReportSummary``).
    failed : list of (stage, run_id, message)
        Every run that failed, in any stage.
    identify : dict or None
        ``{"status": "ok"|"skipped"|"failed", "out": path or None, "message": str, ...}``
        plus the fit's JSON when it ran; None without a model config.
    """

    ingest: Any
    reduce: Any
    report: Any
    failed: list[tuple[str, str, str]] = field(default_factory=list)
    identify: dict[str, Any] | None = None

    @property
    def ok(self) -> bool:
        """No run failed in any stage."""
        return not self.failed

    def to_json(self) -> dict[str, Any]:
        """The ``mvtest pipeline --json`` object: each stage's own JSON, and the failures."""
        return {
            "ingest": self.ingest.to_dict(),
            "reduce": self.reduce.to_json(),
            "report": self.report.to_dict(),
            "failed": [{"stage": s, "run_id": r, "error": m} for s, r, m in self.failed],
            "identify": self.identify,
        }


def auto_reduce_jobs() -> int:
    """Reduce's worker processes in the pipeline when none is asked for: 2, or 1 on one core."""
    return max(1, min(2, os.cpu_count() or 1))


def run_pipeline(
    manifest_path: str | os.PathLike[str],
    store_path: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    *,
    model_config: str | os.PathLike[str] | None = None,
    replace: bool = False,
    reduce_settings: Any = None,
    jobs: int | None = None,
    compare_speed_rpm: float = 2400.0,
    progress: StageProgress | None = None,
    identify: bool = True,
    identified_config: str | os.PathLike[str] | None = None,
    scheduler: str | None = None,
    chunk_samples: int | None = None,
    reduced_dir: str | os.PathLike[str] | None = None,
    formats: str | Sequence[str] | None = None,
    thumbnails: Sequence[str] = (),
    thumbnails_dir: str | os.PathLike[str] | None = None,
    thumbnail_width_px: int = 480,
    allow_outside: bool = False,
    usable_band_hz: float | None = None,
    detection_floors: str | os.PathLike[str] | None = None,
    interactive: bool = True,
    requirements: str | os.PathLike[str] | None = None,
    vector_pdf: bool = True,
) -> PipelineSummary:
    """Ingest a campaign, reduce the store, and write the report.

    Parameters
    ----------
    manifest_path : path-like
        Campaign manifest (TOML, docs/manifest.md).
    store_path : path-like
        Store directory (created if missing; re-running skips what is already done).
    out_dir : path-like
        Report directory (``report.html``, ``figures.pdf``, one file per figure).
    model_config : path-like, optional
        Wheel config (TOML) for the model curves and the test-vs-model tables.
    replace : bool
        Passed to ingest: overwrite stored runs whose source changed.
    reduce_settings : mvtest.reduce.ReduceSettings, optional
        What reduce computes (its defaults otherwise, with ``compare_speed_rpm``; the inertia
        variant defaults to ``auto``: ``body`` when the manifest gives the seismic body).
    jobs : int, optional
        Worker processes for ingest and reduce. Default: ingest in this process, reduce with
        :func:`auto_reduce_jobs` workers (2, or 1 on one core, as the report draws its
        figures). Measured on sample_data: workers do not speed ingest up (its runs are read
        and written faster than workers are fed), while reduce takes ~0.75× the time.
    compare_speed_rpm : float
        Speed of the flexible-vs-rigid comparison (Figs. 16–17), rpm (the report's; reduce
        takes its own from ``reduce_settings``).
    progress : callable, optional
        ``progress(stage, detail)``, called as the stages advance.
    identify : bool
        With ``model_config``: identify the wheel from the reduced results and overlay it in
        the report (``--no-identify`` turns it off).
    identified_config : path-like, optional
        An identified wheel config to draw instead (``--identified``): no identification is
        made, and the report overlays this one.
    scheduler, chunk_samples : optional
        Passed to reduce (``mvtest reduce --scheduler``, ``--chunk-samples``).
    reduced_dir : path-like, optional
        Where reduce writes the CSV tables and the report reads them (``reduce --out``,
        ``report --reduced-dir``); default ``STORE/reduced``.
    formats, thumbnails, thumbnails_dir, thumbnail_width_px : optional
        Passed to the report (``mvtest report --formats`` …); ``formats=None`` is its default.
    allow_outside : bool
        Passed to ingest (``mvtest ingest --allow-outside``): read files outside the campaign.
    usable_band_hz, detection_floors, interactive : optional
        Passed to the report (``mvtest report --usable-band-hz``, ``--detection-floors``,
        ``--interactive/--no-interactive``).
    requirements : path-like, optional
        Passed to the report (``mvtest report --requirements``); default the manifest's.
    vector_pdf : bool
        Passed to the report (``mvtest report --vector-pdf/--raster-pdf``): report.pdf's
        figure pages as vector drawings (default) or their PNG pixels.

    Returns
    -------
    PipelineSummary

    Raises
    ------
    mvtest.errors.MvtestError
        A bad manifest, store or model config (nothing is written for a bad manifest).
    """
    from mvtest.ingest import ingest_campaign
    from mvtest.reduce import ReduceSettings, reduce_store
    from mvtest.report import build_report, check_output

    # a report folder that cannot be replaced (a user's other files in it) fails before ingest
    check_output(out_dir, thumbnails_dir)
    if requirements is not None:  # a bad requirements file fails before anything is ingested
        from mvtest.io.requirements import load_requirements

        requirements = load_requirements(requirements)  # type: ignore[assignment]
    if reduce_settings is None:
        # one comparison speed for both stages (reduce's compare.csv, the report's Figs. 16-17)
        reduce_settings = ReduceSettings(compare_speed_rpm=float(compare_speed_rpm))

    def say(stage: str, detail: str) -> None:
        if progress is not None:
            progress(stage, detail)

    ingested = ingest_campaign(
        manifest_path,
        store_path,
        replace=replace,
        jobs=1 if jobs is None else jobs,
        progress=lambda done, total, run_id, status: say("ingest", f"{done}/{total} {run_id}"),
        allow_outside=allow_outside,
    )
    reduced = reduce_store(
        store_path,
        settings=reduce_settings,
        out_dir=reduced_dir,
        model_config=model_config,
        jobs=auto_reduce_jobs() if jobs is None else jobs,
        scheduler=scheduler,
        chunk_samples=chunk_samples,
        progress=lambda event, done, total, run_id: say("reduce", f"{done}/{total} {run_id}"),
    )
    report_kw: dict[str, Any] = {}
    if formats is not None:
        report_kw["formats"] = formats
    if requirements is not None:
        report_kw["requirements"] = requirements
    ident = None
    child: _IdentifyChild | None = None
    report_identified: Any = identified_config
    if identified_config is not None:
        ident = {"status": "given", "out": str(identified_config), "message": "--identified"}
    elif model_config is not None:
        configurations = tuple(getattr(reduce_settings, "model_configurations", ("flexible",)))
        if identify and _can_fork():
            say("identify", str(model_config))
            # reduce has returned: no store lock nor HDF5 file is open here for the child to
            # inherit (an inherited flock would outlive this process' release of it)
            child = _IdentifyChild(
                (store_path, reduced_dir, model_config, configurations),
                _identified_path(store_path, reduced_dir),
            )
            report_identified = child.config_path  # the report waits for it where needed
        else:
            ident, report_identified = _identify(
                store_path, reduced_dir, model_config, identify, configurations, say
            )
    try:
        reported = build_report(
            store_path,
            out_dir,
            model_config=model_config,
            identified_config=report_identified,
            compare_speed_rpm=compare_speed_rpm,
            reduced_dir=reduced_dir,
            thumbnails=tuple(thumbnails),
            thumbnails_dir=thumbnails_dir,
            thumbnail_width_px=thumbnail_width_px,
            usable_band_hz=usable_band_hz,
            detection_floors=detection_floors,
            interactive=interactive,
            vector_pdf=vector_pdf,
            progress=lambda detail: say("report", detail),
            **report_kw,
        )
        if child is not None:
            ident = child.outcome()[0]  # collected by the report already; a crash raises
    except Exception:
        if child is not None:
            # the report failed first: wait for the child as the serial order would have
            # (its config written whole), so none outlives this call
            child.close()
        raise
    except BaseException:
        if child is not None:
            child.stop()  # interrupted (Ctrl-C): no waiting for the fit
        raise
    failed = [("ingest", r, m) for r, m in ingested.failed]
    failed += [("reduce", r, m) for r, m in reduced.failed]
    return PipelineSummary(
        ingest=ingested, reduce=reduced, report=reported, failed=failed, identify=ident
    )


def _identified_path(store_path: Any, reduced_dir: Any) -> Path:
    """Where the identify step writes the identified config."""
    from mvtest.identify import IDENTIFIED_CONFIG_NAME

    reduced = Path(reduced_dir) if reduced_dir is not None else Path(store_path) / "reduced"
    return reduced / IDENTIFIED_CONFIG_NAME


def _identify(
    store_path: Any,
    reduced_dir: Any,
    model_config: Any,
    enabled: bool,
    configurations: tuple[str, ...],
    say: Callable[[str, str], None],
) -> tuple[dict[str, Any], Any]:
    """The identify step, in this process: (its JSON entry, the config written or None)."""
    out = _identified_path(store_path, reduced_dir)
    if not enabled:
        # a stale identification of an earlier run must not be drawn as this one's
        out.unlink(missing_ok=True)
        return {"status": "skipped", "out": None, "message": "--no-identify"}, None
    say("identify", str(model_config))
    return _identify_now(store_path, reduced_dir, model_config, configurations)


def _identify_now(
    store_path: Any, reduced_dir: Any, model_config: Any, configurations: tuple[str, ...]
) -> tuple[dict[str, Any], Path | None]:
    """Identify and write the config: (the JSON entry, the config or None when it failed)."""
    from mvtest.errors import MvtestError
    from mvtest.identify import identify_from_store

    out = _identified_path(store_path, reduced_dir)
    try:
        res = identify_from_store(
            reduced_dir if reduced_dir is not None else store_path,
            model_config,
            out=out,
            configurations=configurations,
            command=f"mvtest pipeline --model {model_config} (identify step)",
        )
    except MvtestError as exc:
        out.unlink(missing_ok=True)
        return {"status": "failed", "out": None, "message": str(exc)}, None
    return {"status": "ok", "message": "; ".join(res.notes), **res.to_dict()}, out


def _can_fork() -> bool:
    """Whether the identify step may run in a forked child (as :mod:`mvtest.report.render`)."""
    return (
        OVERLAP_IDENTIFY
        and "fork" in mp.get_all_start_methods()
        and not mp.current_process().daemon
    )


def _identify_child(conn: Any, args: tuple[Any, ...]) -> None:
    """The child's work: :func:`_identify_now`, its outcome sent to the parent."""
    import traceback

    try:
        msg: tuple[Any, ...] = ("ok", _identify_now(*args))
    except BaseException as exc:  # a bug (MvtestError is a result): the parent raises it
        msg = ("error", f"{type(exc).__name__}: {exc}", traceback.format_exc())
    conn.send(msg)
    conn.close()


class _IdentifyChild:
    """The identify step running in a forked child process while the report is built.

    Parameters
    ----------
    args : tuple
        :func:`_identify_now`'s arguments.
    out : Path
        The config it writes (to clean up a dead child's temporary file).
    """

    def __init__(self, args: tuple[Any, ...], out: Path) -> None:
        import warnings

        ctx = mp.get_context("fork")
        self._conn, send = ctx.Pipe(duplex=False)
        self._proc = ctx.Process(target=_identify_child, args=(send, args), name="mvtest-identify")
        with warnings.catch_warnings():
            # Python >= 3.12 warns that fork() in a multi-threaded process (BLAS threads) may
            # deadlock; the child only fits with numpy/scipy and writes one file
            warnings.simplefilter("ignore", DeprecationWarning)
            self._proc.start()
        send.close()  # the child's end only: its exit is then an EOF here, never a hang
        self._out = out
        self._outcome: tuple[Any, ...] | None = None

    def config_path(self) -> Path | None:
        """Wait for the child; the config it wrote, or None (``build_report``'s callable)."""
        return self.outcome()[1]

    def outcome(self) -> tuple[dict[str, Any], Path | None]:
        """Wait for the child (once): :func:`_identify_now`'s result.

        Raises
        ------
        IdentifyProcessError
            The child raised a non-MvtestError (a bug: its traceback is in the message) or
            died before it reported (killed); raised again on every call.
        """
        if self._outcome is None:
            self._outcome = self._collect()
        if self._outcome[0] == "error":
            raise IdentifyProcessError(self._outcome[1])
        return self._outcome[1]

    def close(self) -> None:
        """Wait for the child and reap it, if not done yet; its outcome is kept, not raised."""
        if self._outcome is None:
            self._outcome = self._collect()

    def stop(self) -> None:
        """Kill and reap the child, if not done yet (an interrupted pipeline)."""
        if self._outcome is None:
            self._proc.kill()
            self._proc.join()
            self._conn.close()
            self._remove_temp()
            self._outcome = ("error", "the identify step was interrupted")

    def _collect(self) -> tuple[Any, ...]:
        try:
            msg = self._conn.recv()
        except EOFError:
            msg = None  # the child ended without a word: killed
        except BaseException:  # interrupted while waiting (Ctrl-C): stop the child, then go on
            self.stop()
            raise
        self._conn.close()
        self._proc.join()
        pid = self._proc.pid
        if msg is None:
            self._remove_temp()
            code = self._proc.exitcode
            how = f"exit code {code}"
            if code is not None and code < 0:
                import signal

                how = f"killed by {signal.Signals(-code).name}"
            return (
                "error",
                f"the identify step's process (pid {pid}) ended ({how}) before it "
                "reported; no identification was made",
            )
        if msg[0] == "error":
            return (
                "error",
                f"the identify step (process {pid}) raised {msg[1]}\nits traceback:\n{msg[2]}",
            )
        return msg

    def _remove_temp(self) -> None:
        """A dead child's write cut short leaves its temporary file (never a half config)."""
        for tmp in self._out.parent.glob(f".{self._out.name}.tmp-{self._proc.pid}-*"):
            tmp.unlink(missing_ok=True)
