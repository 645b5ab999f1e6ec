<root BTCPP_format="4" main_tree_to_execute="Main">
  <BehaviorTree ID="Main">
    <Sequence>
      <Script code="total := 0; @limit := 2"/>
      <SubTree ID="Count" _autoremap="true"/>
      <SubTree ID="Local" value="{total}" _skipIf="total &gt; 100"/>
      <Script code="done := total"/>
    </Sequence>
  </BehaviorTree>
  <BehaviorTree ID="Count">
    <Repeat num_cycles="3">
      <Script code="total += 1" _skipIf="total &gt;= @limit"/>
    </Repeat>
  </BehaviorTree>
  <BehaviorTree ID="Local">
    <Script code="value += 10; private := 1"/>
  </BehaviorTree>
</root>
