// Adds one reward to the (state, CP) statistics; answers them.
v = g.V().has('reward', 'ns', ns).has('state', d.state).has('cp_id', d.cp).tryNext().orElse(null)
if (v == null) { v = graph.addVertex(T.label, 'reward', 'ns', ns, 'state', d.state, 'cp_id', d.cp, 'n', 0L, 'sum', 0d) }
total_n = (v.value('n') as long) + 1L
total_sum = (v.value('sum') as double) + (d.reward as double)
v.property("n", total_n)
v.property("sum", total_sum)
answer([n: total_n, sum: total_sum])
