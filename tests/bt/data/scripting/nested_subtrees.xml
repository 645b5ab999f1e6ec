<root BTCPP_format="4" main_tree_to_execute="Main">
  <BehaviorTree ID="Main">
    <Sequence name="top">
      <SubTree ID="Outer" name="first" _autoremap="true"/>
      <Action ID="AlwaysSuccess" name="explicit"/>
    </Sequence>
  </BehaviorTree>
  <BehaviorTree ID="Outer">
    <Fallback>
      <AlwaysFailure/>
      <SubTree ID="Inner"/>
    </Fallback>
  </BehaviorTree>
  <BehaviorTree ID="Inner">
    <Parallel success_count="1"><AlwaysSuccess/></Parallel>
  </BehaviorTree>
</root>
