<root BTCPP_format="4">
  <BehaviorTree ID="Main">
    <Sequence><AlwaysFailure _skipIf="true"/><AlwaysFailure _skipIf="1 == 1"/></Sequence>
  </BehaviorTree>
</root>
