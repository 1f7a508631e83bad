answer(g.V().has('reward', 'ns', ns).toList().collect {
  [state: it.value('state'), cp: it.value('cp_id'), n: it.value('n'), sum: it.value('sum')]
})
