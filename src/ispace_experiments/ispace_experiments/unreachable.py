"""Fig. 25: a goal behind a barrier; the field is flat around the UGV, which stays put.

Runs every NC on the ``barrier`` world (the workspace cut in two, the goal on the far
side) from each seed's jittered start, and reports how far the UGV moved up to ``WATCH``
seconds after the planner said the goal is unreachable.
"""

from __future__ import annotations

from ispace_bringup.nc import NC_NAMES

from ispace_experiments.base import Claim, Context, Experiment, Result, Table, mean_spread

# A UGV that moved less than this [m] stayed where it was (the camera's pose noise aside).
STILL = 0.02  # [m]
# [s] of sim time the UGV is watched after the planner reports the goal unreachable (the
# run's unreachable_hold): long enough that a slow drift would show.
WATCH = 20.0


def run(ctx: Context) -> Result:
    """The barrier run of each NC and seed; the claim: no NC moves the UGV."""
    ncs = ('paper',) if ctx.quick else NC_NAMES
    configs = [ctx.config(f'{nc}_s{seed}', seed=seed, world='barrier', nc=nc,
                          time_limit=WATCH + 10.0, unreachable_hold=WATCH)
               for nc in ncs for seed in ctx.seeds]
    summaries = ctx.runs(configs)
    rows = [{'nc': c.nc, 'seed': c.seed, 'unreachable': s['unreachable'],
             'moved_m': s['moved_m'], 'collisions': s['collisions'],
             'sim_time_s': s['sim_time_s']} for c, s in zip(configs, summaries, strict=True)]
    data = ctx.write_csv('unreachable.csv', rows)
    table = [{'nc': nc,
              'reported unreachable': sum(r['unreachable'] for r in rows if r['nc'] == nc),
              'runs': sum(1 for r in rows if r['nc'] == nc),
              'moved [cm]': mean_spread(100 * r['moved_m'] for r in rows if r['nc'] == nc)}
             for nc in ncs]
    still = all(r['unreachable'] and r['moved_m'] < STILL for r in rows)
    worst = max(r['moved_m'] for r in rows)
    claims = [Claim(quantity='UGV stays put, goal reported unreachable',
                    ours=f'{sum(r["unreachable"] for r in rows)}/{len(rows)} runs unreachable, '
                         f'moved at most {100 * worst:.1f} cm',
                    paper='the UGV does not move (flat field around it)', figure='Fig. 25',
                    agrees=still)]
    summary = (f'every NC holds the UGV within {100 * STILL:.0f} cm and reports the goal '
               'unreachable' if still else
               f'a UGV moved {100 * worst:.1f} cm or the goal was not reported unreachable')
    # the paper's picture: the overhead view with the (empty) trajectory of the first run
    picture = f'runs/{configs[0].out.name}/overlay.png'
    return Result(claims=claims, summary=summary, tables=[Table('per NC', table)],
                  figures=[picture], data=[data])


EXPERIMENT = Experiment('unreachable', 'Fig. 25', 'a goal behind a barrier: the UGV stays put',
                        run)
