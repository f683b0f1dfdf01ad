"""Campaigns: Monte-Carlo draws and grids of a scenario, run serially, on a process pool or on Dask.

See README "Campaigns". The pieces: :mod:`~auvsim.campaign.spec` (the campaign file and its plan),
:mod:`~auvsim.campaign.execute` (serial, pool and Dask executors behind one interface, from :mod:`auvsim.sweepgrid`),
:mod:`~auvsim.campaign.worker` (a batch of runs -> Parquet bytes), :mod:`~auvsim.campaign.store`
(``campaign.json`` and the atomic Parquet parts), :mod:`~auvsim.campaign.runner` (resume, batching,
progress) and :mod:`~auvsim.campaign.report` (quantiles and figure).
"""

from auvsim.campaign.execute import CONNECT_TIMEOUT_S, make_executor, parse_scheduler
from auvsim.campaign.report import campaign_report, campaign_status, format_report, plot_report
from auvsim.campaign.runner import run_campaign
from auvsim.campaign.spec import Campaign, Draw, Plan, list_campaigns, load_campaign, make_plan
from auvsim.campaign.store import read_rows

__all__ = [
    "CONNECT_TIMEOUT_S",
    "Campaign",
    "Draw",
    "Plan",
    "campaign_report",
    "campaign_status",
    "format_report",
    "list_campaigns",
    "load_campaign",
    "make_executor",
    "make_plan",
    "parse_scheduler",
    "plot_report",
    "read_rows",
    "run_campaign",
]
