"""`langpolicy serve`: a web page to command the robot and see what it understood.

The page's layout (`page`), its input checks (`inputs`) and the queue of episodes over one
process per core (`pool`, `worker`); what an episode does lives in `langpolicy.evaluate`
and `langpolicy.grounding`.
"""
