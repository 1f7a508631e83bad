// Deletes up to d.limit of the namespace's records (a CP with its graph, a run with its plots
// named d.plot_names), for a restore that replaces; answers how many. The counter, robot and
// participant vertices stay: the restore reuses them.
left = d.limit as int
dropped = 0
['cp', 'tombstone', 'audit', 'api_key', 'episode', 'reward', 'preload', 'training_run',
 'activation'].each { label ->
  if (left <= 0) { return }
  g.V().has(label, 'ns', ns).limit(left).toList().each { v ->
    if (label == 'cp') { dropGraph(v) }
    if (label == 'training_run') {
      def run = v.value('run_id')
      d.plot_names.each { n -> g.V().has('run_plot', 'ns', ns).has('run_id', run).has('plot_name', n).drop().iterate() }
    }
    v.remove()
    dropped++
    left--
  }
}
answer([dropped: dropped])
