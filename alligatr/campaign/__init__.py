"""Campaigns: many simulated runs of a mission in parallel processes, and their statistics.

:func:`~alligatr.campaign.campaign.fly_campaign` flies the runs (run ``i`` of a campaign
seeded ``S`` is ``alligatr-fsm run --seed S+i``); :mod:`~alligatr.campaign.outcome` judges
each against the truth (success needs every estimate within its requirement);
:mod:`~alligatr.campaign.summary` sums them up (``alligatr-fsm simulate``).
"""
