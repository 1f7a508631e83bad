// Stores (d.svg given) or reads a run's plot.
v = g.V().has('run_plot', 'ns', ns).has('run_id', d.run).has('plot_name', d.name).tryNext().orElse(null)
if (d.svg == null) { return answer(v == null ? null : v.value('svg')) }
if (v == null) { v = graph.addVertex(T.label, 'run_plot', 'ns', ns, 'run_id', d.run, 'plot_name', d.name) }
v.property('svg', d.svg)
answer([ok: true])
