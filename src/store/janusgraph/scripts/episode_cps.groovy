// The CPs created in an episode, oldest first.
answer(g.V().has('cp', 'ns', ns).has('episode_id', d.id).order().by('created_us').by('cp_id')
  .toList().collect { cpOut(it) })
