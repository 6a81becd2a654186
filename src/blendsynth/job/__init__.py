"""The job: its plan (every file, the guard, the estimates), its run (the steps in order), its report; the
warm session and publishing. Above the composition and the stage, below the hosts.

- ``plan``: ``SynthRequest``, ``plan_job`` (``JobPlan``: the files read and written, checked), ``TexturePlan``
- ``estimates``: the memory and time a job needs, and their measured constants
- ``run``: ``run_job`` and ``synth_stages``, the steps in order
- ``cancel``: ``Cancel``, a job's cancel token (``Cancelled``: what a cancelled job raises)
- ``masks``: the region mask's allowances and the lock of a previous result
- ``report``: ``JobReport`` (``to_json``: the --report file) and the provenance a written file keeps
- ``plan_summary``: ``--plan`` (``plan_inputs``, ``format_plan``)
- ``convert``: every recipe of a stage (``convert_recipes``), and a command's own --report
- ``rig``, ``session``, ``publish``: the new character's rig, the warm session, publishing's steps
"""

from .cancel import Cancel, Cancelled
from .convert import ConvertResult, command_report, convert_recipes, recipe_failure, recipe_job, recipe_request
from .estimates import MemoryEstimate, SearchSize, job_memory, job_time, memory_estimate, search_size, size_text, time_estimate, time_text
from .masks import read_lock, region_allowances
from .plan import JobPlan, SynthRequest, TexturePlan, declare_outputs, job_input_files, plan_job, plan_textures
from .plan_summary import PlanSummary, format_plan, plan_inputs, plan_stages
from .report import JobReport, write_json
from .rig import Rig, RigReport, synthesize_rig
from .run import Solved, StrictWarningsError, run_job, synth_stages
from .session import Session, SolveResult

__all__ = [
    "Cancel",
    "Cancelled",
    "ConvertResult",
    "JobPlan",
    "JobReport",
    "MemoryEstimate",
    "PlanSummary",
    "Rig",
    "RigReport",
    "SearchSize",
    "Session",
    "SolveResult",
    "Solved",
    "StrictWarningsError",
    "SynthRequest",
    "TexturePlan",
    "command_report",
    "convert_recipes",
    "declare_outputs",
    "format_plan",
    "job_input_files",
    "job_memory",
    "job_time",
    "memory_estimate",
    "plan_inputs",
    "plan_job",
    "plan_stages",
    "plan_textures",
    "read_lock",
    "recipe_failure",
    "recipe_job",
    "recipe_request",
    "region_allowances",
    "run_job",
    "search_size",
    "size_text",
    "synth_stages",
    "synthesize_rig",
    "time_estimate",
    "time_text",
    "write_json",
]
