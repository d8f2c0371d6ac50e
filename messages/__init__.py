"""What every process of a session agrees on: the wire schema, the key layout, the
robot description (joint names and order) that both sides of the wire index arrays by,
and the receiving end of a control loop's subscriptions (`inbox`).

Depends on nothing else of ours, so `robot_agent` and `world_sim` can both import it
without importing each other."""
