"""What the chapters compute from committed runs beyond their logs: structured values (frames
and dicts) that tests assert on, the sentences built from them at the book's edge.

- :mod:`.drift`: how far each task visit's snapshot moved from the first (actor weights,
  log-std, observation normaliser), from the policy snapshots alone;
- :mod:`.forgetting`: forgetting split into what the observation normaliser explains and what the
  weights do, by evaluating snapshots with an earlier normaliser;
- :mod:`.frontier`: the EWC frontier's points (retention, plasticity, drift, the normaliser's share);
- :mod:`.findings`: the paper's findings judged on seeds; :mod:`.working_ewc_verdicts`: the
  working-EWC chapter's questions and tests; :mod:`.explanations`: why a far-off cell is off;
- :mod:`.validation`: our first task against the authors' runs; :mod:`.inert_ewc`: the proof that
  their penalty has no gradient, on their logs; :mod:`.followup`: the follow-up chapter's tables
  and tests; :mod:`.benchmarks`: the committed benchmark results the Performance chapter shows.
"""
